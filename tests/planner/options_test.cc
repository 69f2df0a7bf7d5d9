#include <gtest/gtest.h>

#include <set>
#include <string>

#include "ngarig/planner/nga_options.h"
#include "ngarig/planner/reconstruction_options.h"

namespace ngarig::planner {
namespace {

TEST(PlannerOptions, DefaultsPass) {
  EXPECT_NO_THROW(ReconstructionOptions{}.Check());
  EXPECT_NO_THROW(NgaOptions{}.Check());
  EXPECT_DOUBLE_EQ(ReconstructionOptions{}.voxel_mm, 2.0);
  EXPECT_DOUBLE_EQ(NgaOptions{}.friction, 0.5);
}

TEST(PlannerOptions, OpeningInMillimetresIsCaughtWithAHint) {
  NgaOptions o;
  o.max_opening_m = 250;  // someone passed millimetres
  try {
    o.Check();
    FAIL();
  } catch (const NgaInputError& e) {
    EXPECT_NE(std::string(e.what()).find("mm?"), std::string::npos);
  }
}

TEST(PlannerOptions, BadVoxelSizeIsRejected) {
  ReconstructionOptions o;
  o.voxel_mm = 0;
  EXPECT_THROW(o.Check(), InputError);
  o.voxel_mm = 2;
  o.threshold = -1;
  EXPECT_THROW(o.Check(), InputError);
}

// The planner's option table (issue #17: options declared once): every field has a unique key, a help
// line and a kind; its text reads back to the same value; and the key reaches the field Check() knows by
// that name (each set to 1e9, out of every field's range: Check() rejects it naming that key, so a key
// bound to another member would be caught).
TEST(PlannerOptions, EveryNgaOptionInTheTableReachesItsOwnField) {
  const auto& fields = NgaOptionFields();
  ASSERT_GE(fields.size(), 37u);
  std::set<std::string> keys;
  for (const auto& f : fields) {
    SCOPED_TRACE(f.key);
    EXPECT_TRUE(keys.insert(f.key).second) << "duplicate key";
    EXPECT_FALSE(f.help.empty());
    EXPECT_TRUE(f.kind == "number" || f.kind == "integer") << f.kind;
    NgaOptions o;
    const std::string d = f.get(o);
    f.set(o, d);
    EXPECT_EQ(f.get(o), d);
    EXPECT_DOUBLE_EQ(GetNgaOption(o, f.key), std::stod(d));
    SetNgaOption(o, f.key, 1e9);
    EXPECT_DOUBLE_EQ(GetNgaOption(o, f.key), 1e9);
    try {
      o.Check();
      ADD_FAILURE() << "1e9 accepted";
    } catch (const NgaInputError& e) {
      EXPECT_EQ(std::string(e.what()).rfind("planner options: " + f.key + " ", 0), 0u) << e.what();
    }
    if (f.kind == "integer") {
      EXPECT_THROW(SetNgaOption(o, f.key, 2.5), NgaInputError);
    }
  }
  NgaOptions o;
  try {
    SetNgaOption(o, "no_such_option", 1);
    FAIL();
  } catch (const NgaInputError& e) {
    EXPECT_NE(std::string(e.what()).find("known: max_object_extent_m"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace ngarig::planner
