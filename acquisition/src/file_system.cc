#include "ngarig/acquisition/file_system.h"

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

void PosixFileSystem::WriteFileAtomic(const fs::path& path, std::span<const uint8_t> bytes) {
  const fs::path dir = path.has_parent_path() ? path.parent_path() : fs::path(".");
  const fs::path tmp = dir / fmt::format(".{}.tmp-{}-{}", path.filename().string(), ::getpid(), counter_++);
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
  if (fd < 0) Fail("creating", tmp, errno);
  auto abandon = [&](const char* what, int e) {
    ::close(fd);
    ::unlink(tmp.c_str());
    Fail(what, path, e);
  };
  size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = Write(fd, bytes.data() + done, bytes.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      abandon("writing", errno);
    }
    if (n == 0) abandon("writing", EIO);
    done += static_cast<size_t>(n);
  }
  if (Fsync(fd) != 0) abandon("flushing (fsync)", errno);
  if (::close(fd) != 0) {
    const int e = errno;
    ::unlink(tmp.c_str());
    Fail("closing", path, e);
  }
  if (Rename(tmp.c_str(), path.c_str()) != 0) {
    const int e = errno;
    ::unlink(tmp.c_str());
    Fail("renaming into place", path, e);
  }
  const int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dfd < 0) Fail("opening folder", dir, errno);
  const int rc = Fsync(dfd);
  const int e = errno;
  ::close(dfd);
  if (rc != 0) Fail("flushing folder (fsync)", dir, e);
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
