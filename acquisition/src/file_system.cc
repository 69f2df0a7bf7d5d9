#include "ngarig/acquisition/file_system.h"

#include "ngarig/util/atomic_write.h"

#include <fcntl.h>
#include <fmt/format.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include "ngarig/acquisition/errors.h"

namespace ngarig::acq {

namespace fs = std::filesystem;

namespace {
std::string ErrnoText(int e) {
  const char* name = e == ENOSPC ? "ENOSPC" : e == EDQUOT ? "EDQUOT" : e == EROFS ? "EROFS" : e == EIO ? "EIO"
                   : e == EACCES ? "EACCES" : e == ENOENT ? "ENOENT" : nullptr;
  return name ? fmt::format("{} ({})", std::strerror(e), name) : std::string(std::strerror(e));
}

std::string HintFor(int e) {
  // The writer serves the scan and the later stages alike: the hint names both ways on.
  if (e == ENOSPC || e == EDQUOT)
    return "free disk space (or choose another --out), then run the command again (a scan: with --resume SESSION)";
  if (e == EROFS || e == EACCES) return "write to a writable folder (--out), then run the command again there";
  return "check the disk and the folder, then run the command again (a scan: with --resume SESSION)";
}

[[noreturn]] void Fail(const std::string& what, const fs::path& path, int e) {
  throw StorageError(fmt::format("{} {} failed: {}", what, path.string(), ErrnoText(e)), HintFor(e), e);
}
}  // namespace

ssize_t PosixFileSystem::Write(int fd, const void* data, size_t size) { return ::write(fd, data, size); }
int PosixFileSystem::Fsync(int fd) { return ::fsync(fd); }
int PosixFileSystem::Rename(const char* from, const char* to) { return ::rename(from, to); }

void PosixFileSystem::CreateDirectories(const fs::path& dir) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) Fail("creating folder", dir, ec.value());
}

// util::WriteFileAtomic (the one atomic writer) through this file system's system calls, its failures
// as StorageError with the session's hint.
void PosixFileSystem::WriteFileAtomic(const fs::path& path, std::span<const uint8_t> bytes) {
  struct Ops final : util::FileOps {
    PosixFileSystem& fs;
    explicit Ops(PosixFileSystem& f) : fs(f) {}
    ssize_t Write(int fd, const void* data, std::size_t size) override { return fs.Write(fd, data, size); }
    int Fsync(int fd) override { return fs.Fsync(fd); }
    int Rename(const char* from, const char* to) override { return fs.Rename(from, to); }
  } ops(*this);
  try {
    util::WriteFileAtomic(path, std::string_view(reinterpret_cast<const char*>(bytes.data()), bytes.size()), &ops,
                          /*strict_folder_sync=*/true);
  } catch (const util::WriteError& e) {
    Fail(e.step(), e.path(), e.error());
  }
}

FileSystem& DefaultFileSystem() {
  static PosixFileSystem fs;
  return fs;
}

int RemoveStaleTemporaries(const fs::path& dir) {
  std::error_code ec;
  int removed = 0;
  if (!fs::is_directory(dir, ec)) return 0;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    const std::string name = e.path().filename().string();
    if (name.size() > 1 && name[0] == '.' && name.find(".tmp-") != std::string::npos && !e.is_symlink(ec)) {
      if (fs::remove(e.path(), ec)) ++removed;
    }
  }
  return removed;
}

}  // namespace ngarig::acq
