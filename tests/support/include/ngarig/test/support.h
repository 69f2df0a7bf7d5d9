#pragma once
// Helpers shared by ngarig's tests: temporary directories, fixed seeds, test data paths.
#include <cstdint>
#include <functional>
#include <filesystem>
#include <random>
#include <string>

namespace ngarig::test {

// A fresh directory under $TMPDIR (or /tmp), removed with everything in it on destruction.
// Set NGARIG_KEEP_TEST_DIRS=1 to keep it for inspection (its path is logged).
class TempDir {
 public:
  explicit TempDir(const std::string& prefix = "ngarig-test");
  ~TempDir();
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const std::filesystem::path& path() const { return path_; }
  std::filesystem::path operator/(const std::string& name) const { return path_ / name; }

 private:
  std::filesystem::path path_;
};

// The seed every randomised test uses: NGARIG_TEST_SEED if set, else 20261213. Printed by the
// test main so a failure can be replayed with the same seed.
uint32_t Seed();
// A generator seeded with Seed() mixed with `salt`, so two generators in one test differ.
std::mt19937_64 Rng(uint64_t salt = 0);

// tests/data in the source tree (data shipped with the project, with PROVENANCE files).
std::filesystem::path DataDir();
// ../shared/data beside the project, if present (optional extra data; tests that need it
// GTEST_SKIP with a message when it is absent, and the core suite never needs it).
std::filesystem::path SharedDataDir();

// A check run after every test by the test main (e.g. "no virtual CAN bus left open").
// The check returns an empty string when all is well, else what leaked; a failed check makes
// the test binary exit non-zero. Register from a test file with a static PostTestCheck object.
struct PostTestCheck {
  PostTestCheck(std::string name, std::function<std::string()> check);
};
// Runs every registered check; returns the failures as "name: message" lines.
std::string RunPostTestChecks();

}  // namespace ngarig::test
