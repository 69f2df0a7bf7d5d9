#pragma once
// How the scan writes its session: every file atomically (a temporary file in the same folder, fsync,
// rename over the target, fsync of the folder), so a crash or a full disk leaves either the old file or
// the new one, never a torn one. The system calls go through virtual hooks so tests can inject failures
// (a write-failing shim: ENOSPC after N bytes, EIO on fsync) without a real full disk.
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <span>
#include <string>
#include <string_view>
#include <sys/types.h>

namespace ngarig::acq {

class FileSystem {
 public:
  virtual ~FileSystem() = default;
  // Creates `dir` and its parents; throws StorageError.
  virtual void CreateDirectories(const std::filesystem::path& dir) = 0;
  // Replaces `path` with `bytes` atomically and durably; throws StorageError naming the file and the errno.
  virtual void WriteFileAtomic(const std::filesystem::path& path, std::span<const uint8_t> bytes) = 0;
  void WriteFileAtomic(const std::filesystem::path& path, std::string_view text) {
    WriteFileAtomic(path, std::span<const uint8_t>(reinterpret_cast<const uint8_t*>(text.data()), text.size()));
  }
};

// The real one: POSIX open/write/fsync/rename. Temporary files are named `.NAME.tmp-PID-N`; one left
// by a crash is removed by RemoveStaleTemporaries.
class PosixFileSystem : public FileSystem {
 public:
  void CreateDirectories(const std::filesystem::path& dir) override;
  void WriteFileAtomic(const std::filesystem::path& path, std::span<const uint8_t> bytes) override;
  using FileSystem::WriteFileAtomic;

 protected:
  // System call hooks (return -1 and set errno on failure, like the calls themselves).
  virtual ssize_t Write(int fd, const void* data, size_t size);
  virtual int Fsync(int fd);
  virtual int Rename(const char* from, const char* to);
};

// The process-wide PosixFileSystem.
FileSystem& DefaultFileSystem();

// Removes `.*.tmp-*` files left in `dir` by an interrupted write; returns how many.
int RemoveStaleTemporaries(const std::filesystem::path& dir);

}  // namespace ngarig::acq
