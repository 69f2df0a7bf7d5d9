#pragma once
// candump log files: writing every frame a CanBus sends or receives in `candump -l` format
// (`(1700000000.123456) can0 123#DEADBEEF`, one frame a line, replayable with
// `canplayer -I FILE`), and reading such files (and candump's screen format) back.
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <mutex>
#include <string>
#include <string_view>
#include <vector>

#include "ngarig/firmware_iface/can_bus.h"
#include "ngarig/firmware_iface/can_frame.h"

namespace ngarig::fw {

struct CandumpLoggerOptions {
  bool append = false;  // append to an existing file instead of truncating it
  // 0 = flush after every line (a crash loses nothing). Otherwise the file is flushed when a
  // line is written at least this long after the previous flush, and by Flush()/the destructor.
  // 0..10000 ms.
  std::chrono::milliseconds flush_interval{0};
  void Check() const;
};

// Writes candump log lines to a file. Thread-safe. The file only ever holds whole lines: a write that
// fails part-way (a full disk, a file size limit) is cut back to the last whole line, and from the
// first failure on nothing more is written, so the log is an exact prefix of the traffic, never a log
// with holes or a torn last line. Write errors do not throw (the bus must keep working): the first
// one is logged with spdlog, all are counted, and failed_writes()/last_error() let the owner stop
// the job that needs the log (ngarig scan stops with a StorageError, resumable).
class CandumpLogger {
 public:
  using Options = CandumpLoggerOptions;
  // Creates (or truncates, or appends to) `path`. Throws InputError when it cannot be opened. When
  // appending to a file whose last line is torn (a process killed while writing), the torn part is
  // removed first (a warning says how many bytes).
  explicit CandumpLogger(std::filesystem::path path, Options options = {});
  ~CandumpLogger();
  CandumpLogger(const CandumpLogger&) = delete;
  CandumpLogger& operator=(const CandumpLogger&) = delete;

  // Writes one line. A zero frame.timestamp is replaced by the current CLOCK_REALTIME time.
  // `iface` must be a valid log token (see IsCandumpIfaceName).
  void Log(const CanFrame& frame, std::string_view iface);
  void Flush();

  const std::filesystem::path& path() const { return path_; }
  uint64_t lines_written() const;  // lines in the file from this logger
  uint64_t failed_writes() const;  // lines not written (every line after the first failure counts)
  std::string last_error() const;  // the first failure ("File too large"); empty when none
  uint64_t torn_bytes_removed() const { return torn_removed_; }

 private:
  bool WritePendingLocked();  // false on failure (the file is cut back to its last whole line)
  std::filesystem::path path_;
  Options options_;
  mutable std::mutex mu_;
  int fd_ = -1;
  std::string pending_;           // whole lines not yet written (flush_interval > 0)
  uint64_t pending_lines_ = 0;
  uint64_t committed_bytes_ = 0;  // the file's size in whole lines
  std::chrono::steady_clock::time_point last_flush_;
  uint64_t lines_ = 0;
  uint64_t failed_ = 0;
  uint64_t torn_removed_ = 0;
  std::string error_;
};

// True for a name candump/canplayer can carry in a log line: 1..15 characters, none of them
// whitespace, '#', '(' or '='.
bool IsCandumpIfaceName(std::string_view name);

// What LoggingCanBus writes to the log.
enum class LogScope {
  // Every frame the wrapped bus delivers, like candump: the wrapped bus is set to accept every
  // data frame and every error class, and this decorator applies the caller's filters and
  // error mask itself (so they are applied exactly once, here). Frames are logged when a
  // Receive call reads them.
  kAllTraffic,
  // Only the frames the caller sees: filters and the error mask are handed to the wrapped bus
  // (natively, e.g. in the kernel) and not applied again here.
  kDelivered,
};

struct LoggingCanBusOptions {
  std::string log_iface;  // interface name written in the log; "" = wrapped.Name() (must then
                          // be a valid candump name, e.g. not "virtual:a-long-channel-name")
  bool log_sent = true;      // log frames sent through this bus (after a successful Send)
  bool log_received = true;  // log frames received through this bus
  LogScope scope = LogScope::kAllTraffic;
  void Check() const;
};

// A CanBus decorator that forwards Send/Receive to `wrapped` and logs both directions to a
// CandumpLogger. Same Name() and PollFd() as the wrapped bus. The decorator owns the wrapped
// bus's filters and error mask while it exists: configure them through the decorator.
// Neither `wrapped` nor `logger` is owned; both must outlive the decorator.
class LoggingCanBus final : public CanBus {
 public:
  using Options = LoggingCanBusOptions;
  LoggingCanBus(CanBus& wrapped, CandumpLogger& logger, Options options = {});

  std::string Name() const override { return wrapped_.Name(); }
  void Send(const CanFrame& frame) override;
  int PollFd() const override { return wrapped_.PollFd(); }
  const std::string& log_iface() const { return iface_; }
  CanBus& wrapped() { return wrapped_; }

 protected:
  std::optional<CanFrame> ReceiveRaw(std::chrono::nanoseconds timeout, bool* filtered) override;
  bool ApplyFilters(const std::vector<CanFilter>& filters) override;
  bool ApplyErrorMask(uint32_t mask) override;

 private:
  CanBus& wrapped_;
  CandumpLogger& logger_;
  Options options_;
  std::string iface_;
};

// Parses a whole candump text (log or screen format, '#' comments and blank lines skipped).
// Throws InputError "SOURCE:LINE: reason" for the first line it cannot read.
std::vector<CandumpRecord> ParseCandumpLog(std::string_view text, std::string_view source = "<text>");
// Reads a candump file. Throws InputError when it cannot be read or a line is malformed (with
// the file name and line number).
std::vector<CandumpRecord> ReadCandumpLog(const std::filesystem::path& path);

}  // namespace ngarig::fw
