// util::WriteFileAtomic (issue #17: every result file written whole or not at all).
#include "ngarig/util/atomic_write.h"

#include <gtest/gtest.h>

#include <atomic>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <type_traits>

#include "ngarig/test/support.h"

namespace ngarig::util {
namespace {

namespace fs = std::filesystem;

std::string Read(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

int EntriesIn(const fs::path& dir) {
  int n = 0;
  for ([[maybe_unused]] const auto& e : fs::directory_iterator(dir)) ++n;
  return n;
}

// A failed write is an I/O failure, not bad input: the CLI's catch for std::invalid_argument (exit 2)
// must not take it.
static_assert(!std::is_base_of_v<std::invalid_argument, WriteError>);
static_assert(std::is_base_of_v<std::runtime_error, WriteError>);

TEST(AtomicWrite, WritesAndReplacesLeavingNoTemporaryFile) {
  test::TempDir dir;
  const fs::path p = dir.path() / "axes.json";
  WriteFileAtomic(p, "first\n");
  EXPECT_EQ(Read(p), "first\n");
  WriteFileAtomic(p, std::string(100000, 'x'));
  EXPECT_EQ(Read(p), std::string(100000, 'x'));
  WriteFileAtomic(p, "");
  EXPECT_EQ(Read(p), "");
  EXPECT_EQ(EntriesIn(dir.path()), 1);  // only axes.json: no ".axes.json.tmp-..." left
}

TEST(AtomicWrite, AFailureNamesTheFileLeavesWhatWasThereAndNoTemporaryFile) {
  test::TempDir dir;
  // A folder where the file should go: the rename fails (EISDIR); the folder stays as it was.
  fs::create_directories(dir.path() / "mesh.ply" / "inside");
  try {
    WriteFileAtomic(dir.path() / "mesh.ply", "ply\n");
    FAIL() << "no error";
  } catch (const WriteError& e) {
    EXPECT_NE(std::string(e.what()).find("mesh.ply"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("folder of that name"), std::string::npos) << e.what();
    EXPECT_EQ(e.error(), EISDIR);
  }
  EXPECT_TRUE(fs::is_directory(dir.path() / "mesh.ply" / "inside"));
  EXPECT_EQ(EntriesIn(dir.path()), 1);
  // A folder that does not exist.
  try {
    WriteFileAtomic(dir.path() / "no" / "such" / "run.json", "{}");
    FAIL() << "no error";
  } catch (const WriteError& e) {
    EXPECT_NE(std::string(e.what()).find("run.json"), std::string::npos) << e.what();
    EXPECT_EQ(e.error(), ENOENT);
  }
}

// A reader polling the file while it is rewritten (the gripper controller and axes.json) sees one
// whole version or the other, never a mixture or a short file.
// Rewrites `p` `times` times through `write` while a reader polls it; returns {reads, torn reads}.
template <typename Write>
std::pair<int, int> PollWhileRewriting(const fs::path& p, std::size_t size, int times, Write write) {
  write(std::string(size, 'a'));
  std::atomic<bool> done{false};
  int reads = 0, torn = 0;
  std::thread reader([&] {
    while (!done) {
      const std::string s = Read(p);
      ++reads;
      if (s.size() != size || s.find_first_not_of(s.empty() ? 'a' : s[0]) != std::string::npos) ++torn;
    }
  });
  for (int k = 0; k < times; ++k) write(std::string(size, k % 2 ? 'b' : 'a'));
  done = true;
  reader.join();
  return {reads, torn};
}

// A reader polling the file while it is rewritten (the gripper controller and axes.json) sees one
// whole version or the other, never a mixture or a short file. The same poll against a plain
// ofstream rewrite is printed beside it (it usually catches torn reads: the check can see them).
TEST(AtomicWrite, AReaderNeverSeesHalfAFile) {
  test::TempDir dir;
  const fs::path p = dir.path() / "axes.json";
  const std::size_t size = 1 << 20;
  const auto [reads, torn] = PollWhileRewriting(p, size, 200, [&](const std::string& s) { WriteFileAtomic(p, s); });
  const auto [plain_reads, plain_torn] =
      PollWhileRewriting(p, size, 200, [&](const std::string& s) { std::ofstream(p, std::ios::binary) << s; });
  std::printf("[figures] 200 rewrites of 1 MiB: atomic %d reads, %d torn; plain ofstream %d reads, %d torn\n", reads,
              torn, plain_reads, plain_torn);
  EXPECT_GT(reads, 0);
  EXPECT_EQ(torn, 0);
}

}  // namespace
}  // namespace ngarig::util
