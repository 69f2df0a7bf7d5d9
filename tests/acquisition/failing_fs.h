#pragma once
// A write-failing file-system shim: the real PosixFileSystem code path, with write() failing ENOSPC once
// a byte budget is spent (a full disk), or fsync() failing EIO.
#include <cerrno>
#include <cstddef>
#include <limits>

#include "ngarig/acquisition/file_system.h"

namespace ngarig::acq::testing {

class FullDisk final : public PosixFileSystem {
 public:
  explicit FullDisk(size_t budget_bytes) : budget_(budget_bytes) {}
  size_t written() const { return written_; }
  int failures() const { return failures_; }
  bool fail_fsync = false;
  void Refill(size_t bytes = std::numeric_limits<size_t>::max() / 2) { budget_ = written_ + bytes; }

 protected:
  ssize_t Write(int fd, const void* data, size_t size) override {
    if (written_ >= budget_) {
      ++failures_;
      errno = ENOSPC;
      return -1;
    }
    const size_t n = std::min(size, budget_ - written_);  // a short write first, then ENOSPC
    const ssize_t r = PosixFileSystem::Write(fd, data, n);
    if (r > 0) written_ += static_cast<size_t>(r);
    return r;
  }
  int Fsync(int fd) override {
    if (fail_fsync) {
      ++failures_;
      errno = EIO;
      return -1;
    }
    return PosixFileSystem::Fsync(fd);
  }

 private:
  size_t budget_;
  size_t written_ = 0;
  int failures_ = 0;
};

}  // namespace ngarig::acq::testing
