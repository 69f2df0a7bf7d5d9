#pragma once
// Writing a result file whole or not at all (issue #17: calibration.json, mesh.ply, voxels.ply,
// quality.json, axes.json, run.json and the export were plain ofstreams, several unchecked): the bytes
// go to a temporary file beside the target (".NAME.tmp-PID-N", the name a session's resume clears),
// which is flushed to the disk and renamed over the target, and the folder is synced. A reader (the
// gripper controller polling axes.json, a person opening the report) sees the old file or the new one,
// never half of one; a crash or a full disk leaves the old file and at most a temporary file.
//
// A failure is a WriteError naming the file and the fault: an I/O failure, not bad input (the CLI
// exits 1, "the job failed", not 2). Session files use acquisition's FileSystem, whose system calls
// tests can fail on purpose; this is the same sequence for every other file.
#include <fcntl.h>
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
  WriteError(const std::string& what, int error) : std::runtime_error(what), error_(error) {}
  int error() const { return error_; }  // errno

 private:
  int error_;
};

inline void WriteFileAtomic(const std::filesystem::path& path, std::string_view bytes) {
  namespace fs = std::filesystem;
  static std::atomic<unsigned> counter{0};
  const fs::path dir = path.has_parent_path() ? path.parent_path() : fs::path(".");
  // Appended piece by piece (GCC 12 warns falsely, -Wrestrict, on a chain of string operator+).
  std::string name = ".";
  name.append(path.filename().string()).append(".tmp-").append(std::to_string(::getpid()));
  name.append("-").append(std::to_string(counter++));
  const fs::path tmp = dir / name;
  auto fail = [&](const char* what, int e) {
    std::string hint = e == ENOSPC || e == EDQUOT ? " (the disk is full: free space and run the command again)"
                       : e == EROFS || e == EACCES ? " (the folder is not writable: choose another)"
                       : e == ENOENT           ? " (the folder does not exist)"
                       : e == EISDIR           ? " (a folder of that name is in the way)"
                                               : "";
    std::string text = path.string();
    text.append(": ").append(what).append(" failed: ").append(std::strerror(e)).append(hint);
    throw WriteError(text, e);
  };
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
  if (fd < 0) fail("creating the temporary file", errno);
  auto abandon = [&](const char* what, int e) {
    ::close(fd);
    ::unlink(tmp.c_str());
    fail(what, e);
  };
  std::size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = ::write(fd, bytes.data() + done, bytes.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      abandon("writing", errno);
    }
    done += static_cast<std::size_t>(n);
  }
  if (::fsync(fd) != 0) abandon("flushing to the disk", errno);
  if (::close(fd) != 0) {
    const int e = errno;
    ::unlink(tmp.c_str());
    fail("closing", e);
  }
  if (::rename(tmp.c_str(), path.c_str()) != 0) {
    const int e = errno;
    ::unlink(tmp.c_str());
    fail("replacing the file", e);
  }
  // The rename itself reaches the disk with the folder's entry.
  const int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dfd >= 0) {
    ::fsync(dfd);
    ::close(dfd);
  }
}

}  // namespace ngarig::util
