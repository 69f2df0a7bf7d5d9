#include "ngarig/acquisition/file_system.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "failing_fs.h"
#include "ngarig/acquisition/errors.h"
#include "ngarig/test/support.h"
#include "scan_fixture.h"

namespace ngarig::acq {
namespace {

namespace fs = std::filesystem;

int CountEntries(const fs::path& dir) {
  int n = 0;
  for ([[maybe_unused]] const auto& e : fs::directory_iterator(dir)) ++n;
  return n;
}

TEST(FileSystem, AtomicWriteReplacesTheFileAndLeavesNoTemporary) {
  test::TempDir dir;
  const fs::path p = dir / "a.txt";
  DefaultFileSystem().WriteFileAtomic(p, std::string_view("first"));
  DefaultFileSystem().WriteFileAtomic(p, std::string_view("second version"));
  EXPECT_EQ(testing::ReadBytes(p), "second version");
  EXPECT_EQ(CountEntries(dir.path()), 1);
}

TEST(FileSystem, AFullDiskKeepsTheOldFileAndNamesTheErrno) {
  test::TempDir dir;
  const fs::path p = dir / "session.json";
  DefaultFileSystem().WriteFileAtomic(p, std::string_view("old and good"));
  testing::FullDisk disk(5);
  try {
    disk.WriteFileAtomic(p, std::string_view("a much longer new version"));
    ADD_FAILURE() << "the write should fail";
  } catch (const StorageError& e) {
    EXPECT_EQ(e.err_no(), ENOSPC);
    EXPECT_NE(std::string(e.what()).find("ENOSPC"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("session.json"), std::string::npos) << e.what();
    EXPECT_NE(e.hint().find("--resume"), std::string::npos);
  }
  EXPECT_EQ(testing::ReadBytes(p), "old and good");
  EXPECT_EQ(CountEntries(dir.path()), 1) << "the temporary file was not removed";
  EXPECT_GE(disk.failures(), 1);
}

TEST(FileSystem, AFailedFsyncIsAnErrorToo) {
  test::TempDir dir;
  testing::FullDisk disk(1 << 20);
  disk.fail_fsync = true;
  EXPECT_THROW(disk.WriteFileAtomic(dir / "x.png", std::string_view("data")), StorageError);
  EXPECT_FALSE(fs::exists(dir / "x.png"));
  EXPECT_EQ(CountEntries(dir.path()), 0);
}

TEST(FileSystem, MissingFolderAndStaleTemporaries) {
  test::TempDir dir;
  EXPECT_THROW(DefaultFileSystem().WriteFileAtomic(dir / "no/such/dir/x", std::string_view("x")), StorageError);
  DefaultFileSystem().CreateDirectories(dir / "no/such/dir");
  EXPECT_NO_THROW(DefaultFileSystem().WriteFileAtomic(dir / "no/such/dir/x", std::string_view("x")));
  std::ofstream(dir / ".view_003.png.tmp-123-0") << "torn";
  std::ofstream(dir / "keep.png") << "ok";
  EXPECT_EQ(RemoveStaleTemporaries(dir.path()), 1);
  EXPECT_TRUE(fs::exists(dir / "keep.png"));
  EXPECT_EQ(RemoveStaleTemporaries(dir / "absent"), 0);
}

}  // namespace
}  // namespace ngarig::acq
