#pragma once
// Writing a result file whole or not at all (issue #17: calibration.json, mesh.ply, voxels.ply,
// quality.json, axes.json, run.json and the export were plain ofstreams, several unchecked): the bytes
// go to a temporary file beside the target (".NAME.tmp-PID-N", the name a session's resume clears),
// which is flushed to the disk and renamed over the target, and the folder is synced. A reader (the
// gripper controller polling axes.json, a person opening the report) sees the old file or the new one,
// never half of one; a crash or a full disk leaves the old file and at most a temporary file.
//
// A failure is a WriteError naming the file and the fault: an I/O failure, not bad input (the CLI
// exits 5, storage, not 2). It is the one atomic writer: acquisition's FileSystem (the session's files)
// runs it with its own system calls, which tests replace to fail on purpose (FileOps).
#include <fcntl.h>
#include <sys/types.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <string_view>

namespace ngarig::util {

class WriteError : public std::runtime_error {
 public:
  WriteError(const std::string& what, int error, std::string step = {}, std::filesystem::path path = {})
      : std::runtime_error(what), error_(error), step_(std::move(step)), path_(std::move(path)) {}
  int error() const { return error_; }                       // errno
  const std::string& step() const { return step_; }          // "writing", "flushing to the disk", ...
  const std::filesystem::path& path() const { return path_; }  // the file (or the temporary) it failed on

 private:
  int error_;
  std::string step_;
  std::filesystem::path path_;
};

// The system calls of an atomic write; a test's subclass fails them on purpose (a full disk, EIO).
class FileOps {
 public:
  virtual ~FileOps() = default;
  virtual ssize_t Write(int fd, const void* data, std::size_t size) { return ::write(fd, data, size); }
  virtual int Fsync(int fd) { return ::fsync(fd); }
  virtual int Rename(const char* from, const char* to) { return ::rename(from, to); }
};

// `path` gets `bytes`, whole or not at all. With `strict_folder_sync` a failed fsync of the folder is a
// WriteError too (the session's files: the rename must be on the disk before the scan goes on).
inline void WriteFileAtomic(const std::filesystem::path& path, std::string_view bytes, FileOps* ops = nullptr,
                            bool strict_folder_sync = false) {
  namespace fs = std::filesystem;
  static std::atomic<unsigned> counter{0};
  FileOps posix;
  FileOps& io = ops ? *ops : posix;
  const fs::path dir = path.has_parent_path() ? path.parent_path() : fs::path(".");
  // Appended piece by piece (GCC 12 warns falsely, -Wrestrict, on a chain of string operator+).
  std::string name = ".";
  name.append(path.filename().string()).append(".tmp-").append(std::to_string(::getpid()));
  name.append("-").append(std::to_string(counter++));
  const fs::path tmp = dir / name;
  auto fail = [&](const char* what, int e, const fs::path& where) {
    std::string hint = e == ENOSPC || e == EDQUOT ? " (the disk is full: free space and run the command again)"
                       : e == EROFS || e == EACCES ? " (the folder is not writable: choose another)"
                       : e == ENOENT           ? " (the folder does not exist)"
                       : e == EISDIR           ? " (a folder of that name is in the way)"
                                               : "";
    std::string text = path.string();
    text.append(": ").append(what).append(" failed: ").append(std::strerror(e)).append(hint);
    throw WriteError(text, e, what, where);
  };
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
  if (fd < 0) fail("creating the temporary file", errno, tmp);
  auto abandon = [&](const char* what, int e) {
    ::close(fd);
    ::unlink(tmp.c_str());
    fail(what, e, path);
  };
  std::size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = io.Write(fd, bytes.data() + done, bytes.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      abandon("writing", errno);
    }
    if (n == 0) abandon("writing", EIO);
    done += static_cast<std::size_t>(n);
  }
  if (io.Fsync(fd) != 0) abandon("flushing to the disk", errno);
  if (::close(fd) != 0) {
    const int e = errno;
    ::unlink(tmp.c_str());
    fail("closing", e, path);
  }
  if (io.Rename(tmp.c_str(), path.c_str()) != 0) {
    const int e = errno;
    ::unlink(tmp.c_str());
    fail("replacing the file", e, path);
  }
  // The rename itself reaches the disk with the folder's entry.
  const int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dfd < 0) {
    if (strict_folder_sync) fail("opening the folder", errno, dir);
    return;
  }
  const int rc = io.Fsync(dfd);
  const int e = errno;
  ::close(dfd);
  if (rc != 0 && strict_folder_sync) fail("flushing the folder to the disk", e, dir);
}

}  // namespace ngarig::util
