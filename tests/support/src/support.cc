#include "ngarig/test/support.h"

#include <cstdlib>
#include <iostream>
#include <stdexcept>
#include <unistd.h>
#include <utility>
#include <vector>

namespace ngarig::test {

namespace {
std::vector<std::pair<std::string, std::function<std::string()>>>& Checks() {
  static std::vector<std::pair<std::string, std::function<std::string()>>> checks;
  return checks;
}
}  // namespace

PostTestCheck::PostTestCheck(std::string name, std::function<std::string()> check) {
  Checks().emplace_back(std::move(name), std::move(check));
}

std::string RunPostTestChecks() {
  std::string out;
  for (auto& [name, fn] : Checks())
    if (std::string msg = fn(); !msg.empty()) out += name + ": " + msg + "\n";
  return out;
}

TempDir::TempDir(const std::string& prefix) {
  const char* base = std::getenv("TMPDIR");
  std::string tmpl = std::string(base && *base ? base : "/tmp") + "/" + prefix + "-XXXXXX";
  if (mkdtemp(tmpl.data()) == nullptr) throw std::runtime_error("TempDir: mkdtemp failed for " + tmpl);
  path_ = tmpl;
}

TempDir::~TempDir() {
  const char* keep = std::getenv("NGARIG_KEEP_TEST_DIRS");
  if (keep && std::string(keep) == "1") {
    std::cerr << "[ngarig::test] kept " << path_ << "\n";
    return;
  }
  std::error_code ec;
  std::filesystem::remove_all(path_, ec);
}

uint32_t Seed() {
  const char* s = std::getenv("NGARIG_TEST_SEED");
  if (s && *s) return static_cast<uint32_t>(std::strtoul(s, nullptr, 10));
  return 20261213u;
}

std::mt19937_64 Rng(uint64_t salt) {
  std::seed_seq seq{static_cast<uint64_t>(Seed()), salt, uint64_t{0x9E3779B97F4A7C15ull}};
  return std::mt19937_64(seq);
}

std::filesystem::path DataDir() { return NGARIG_TEST_DATA_DIR; }

std::filesystem::path SharedDataDir() {
  if (const char* s = std::getenv("NGARIG_SHARED_DATA"); s && *s) return s;
  return std::filesystem::path(NGARIG_SOURCE_DIR).parent_path() / "shared" / "data";
}

}  // namespace ngarig::test
