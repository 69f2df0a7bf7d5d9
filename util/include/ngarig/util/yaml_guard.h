#pragma once
// A check of YAML text before it is loaded (issue #22): yaml-cpp expands aliases while it builds
// nodes, so ~440 bytes of nested aliases become a gigabyte and a hang; it also keeps the last of two
// equal keys without a word. Configuration files here (rig.yaml, board layouts, sim rigs) need
// neither aliases nor repeated keys, so both are refused, as are non-scalar keys, nesting deeper
// than kMaxYamlDepth and more than kMaxYamlNodes nodes. The check streams the parser's events and
// builds nothing, so it is bounded by the text's length.
#include <yaml-cpp/eventhandler.h>
#include <yaml-cpp/exceptions.h>
#include <yaml-cpp/mark.h>
#include <yaml-cpp/parser.h>

#include <cstddef>
#include <set>
#include <sstream>
#include <string>
#include <vector>

namespace ngarig::util {

inline constexpr int kMaxYamlDepth = 64;
inline constexpr std::size_t kMaxYamlNodes = 1'000'000;

namespace detail {

class YamlGuard : public YAML::EventHandler {
 public:
  std::string problem;

  void OnDocumentStart(const YAML::Mark&) override {}
  void OnDocumentEnd() override {}
  void OnNull(const YAML::Mark& m, YAML::anchor_t) override { Value(m, "~"); }
  void OnAlias(const YAML::Mark& m, YAML::anchor_t) override {
    Fail(m, "an alias (*name): aliases are not accepted in configuration files (write the value out)");
  }
  void OnScalar(const YAML::Mark& m, const std::string&, YAML::anchor_t, const std::string& value) override {
    Value(m, value);
  }
  void OnSequenceStart(const YAML::Mark& m, const std::string&, YAML::anchor_t, YAML::EmitterStyle::value) override {
    Open(m, false);
  }
  void OnSequenceEnd() override { Close(); }
  void OnMapStart(const YAML::Mark& m, const std::string&, YAML::anchor_t, YAML::EmitterStyle::value) override {
    Open(m, true);
  }
  void OnMapEnd() override { Close(); }

 private:
  struct Level {
    bool map = false;
    bool expect_key = true;  // maps alternate key, value
    std::set<std::string> keys;
  };
  std::vector<Level> stack_;
  std::size_t nodes_ = 0;

  void Fail(const YAML::Mark& m, const std::string& what) {
    if (problem.empty()) problem = "line " + std::to_string(m.line + 1) + ": " + what;
  }
  void Count(const YAML::Mark& m) {
    if (++nodes_ > kMaxYamlNodes) Fail(m, "more than " + std::to_string(kMaxYamlNodes) + " values");
  }
  // A node in the current container: a map's key must be a scalar, seen once.
  bool AsKey(const YAML::Mark& m, const std::string* scalar) {
    if (stack_.empty() || !stack_.back().map) return false;
    Level& l = stack_.back();
    const bool key = l.expect_key;
    l.expect_key = !l.expect_key;
    if (!key) return false;
    if (!scalar) {
      Fail(m, "a key that is not a plain value (a list or mapping as a key)");
    } else if (!l.keys.insert(*scalar).second) {
      Fail(m, "the key '" + *scalar + "' appears twice in the same mapping");
    }
    return true;
  }
  void Value(const YAML::Mark& m, const std::string& v) {
    Count(m);
    AsKey(m, &v);
  }
  void Open(const YAML::Mark& m, bool map) {
    Count(m);
    AsKey(m, nullptr);
    stack_.push_back(Level{map, true, {}});
    if (static_cast<int>(stack_.size()) > kMaxYamlDepth)
      Fail(m, "nested deeper than " + std::to_string(kMaxYamlDepth) + " levels");
  }
  void Close() {
    if (!stack_.empty()) stack_.pop_back();
  }
};

}  // namespace detail

// Empty when `text` passes; else "line N: what is wrong". YAML syntax errors are left to the loader
// (which names them with its own message).
inline std::string CheckYamlText(const std::string& text) {
  std::istringstream in(text);
  detail::YamlGuard guard;
  try {
    YAML::Parser parser(in);
    while (guard.problem.empty() && parser.HandleNextDocument(guard)) {
    }
  } catch (const YAML::Exception&) {
    return {};  // a syntax error: YAML::Load reports it
  }
  return guard.problem;
}

}  // namespace ngarig::util
