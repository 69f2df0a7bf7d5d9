#include "ngarig/util/yaml_guard.h"

#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>

#include <string>

namespace ngarig::util {
namespace {

TEST(YamlGuard, AcceptsPlainConfigurationFiles) {
  EXPECT_EQ(CheckYamlText(""), "");
  EXPECT_EQ(CheckYamlText("a: 1\nb: [1, 2, {c: 3}]\n"), "");
  // The same key in different mappings, and equal values, are fine.
  EXPECT_EQ(CheckYamlText("a: {x: 1, y: 1}\nb: {x: 2}\nc: [{x: 1}, {x: 1}]\n"), "");
  EXPECT_EQ(CheckYamlText("boards:\n  - name: a\n    rows: 2\n  - name: b\n    rows: 2\n"), "");
  // An anchor alone expands nothing.
  EXPECT_EQ(CheckYamlText("a: &anchor 3\n"), "");
  // Syntax errors are left to the loader, which names them.
  EXPECT_EQ(CheckYamlText("{{{"), "");
  EXPECT_THROW(YAML::Load("{{{"), YAML::Exception);
}

TEST(YamlGuard, RefusesAliasesBeforeAnythingExpandsThem) {
  // 9 levels of 9 aliases: 9^9 = 387 million scalars if yaml-cpp built the nodes.
  std::string bomb = "l0: &l0 [x, x, x, x, x, x, x, x, x]\n";
  // append(), not "literal" + std::string: GCC 12 warns falsely (-Wrestrict) on the latter at -O3
  for (int level = 1; level <= 9; ++level) {
    const std::string n = std::to_string(level), prev = std::to_string(level - 1);
    bomb.append("l").append(n).append(": &l").append(n).append(" [");
    for (int k = 0; k < 9; ++k) bomb.append(k ? ", *l" : "*l").append(prev);
    bomb.append("]\n");
  }
  EXPECT_LT(bomb.size(), 600u);
  const std::string p = CheckYamlText(bomb);
  EXPECT_EQ(p.rfind("line 2: an alias", 0), 0u) << p;
  EXPECT_NE(CheckYamlText("a: &x 1\nb: *x\n").find("line 2: an alias"), std::string::npos);
  EXPECT_NE(CheckYamlText("a: &m {k: 1}\nb:\n  <<: *m\n").find("alias"), std::string::npos);
}

TEST(YamlGuard, RefusesRepeatedAndComplexKeysAndDeepNesting) {
  EXPECT_EQ(CheckYamlText("a: 1\nb: 2\na: 3\n"), "line 3: the key 'a' appears twice in the same mapping");
  EXPECT_NE(CheckYamlText("s: {x: 1, x: 2}").find("'x' appears twice"), std::string::npos);
  EXPECT_NE(CheckYamlText("list:\n  - {n: 1, n: 1}\n").find("'n' appears twice"), std::string::npos);
  EXPECT_NE(CheckYamlText("? [1, 2]\n: 3\n").find("not a plain value"), std::string::npos);
  EXPECT_NE(CheckYamlText("{a: 1}: 2\n").find("not a plain value"), std::string::npos);
  std::string deep(kMaxYamlDepth + 1, '[');
  deep += std::string(kMaxYamlDepth + 1, ']');
  EXPECT_NE(CheckYamlText(deep).find("nested deeper than 64 levels"), std::string::npos);
  std::string ok(kMaxYamlDepth, '[');
  ok += std::string(kMaxYamlDepth, ']');
  EXPECT_EQ(CheckYamlText(ok), "");
}

}  // namespace
}  // namespace ngarig::util
