#include "ngarig/firmware_iface/candump_log.h"

#include <fcntl.h>
#include <spdlog/spdlog.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <sstream>

#include "ngarig/firmware_iface/error.h"
#include "ngarig/util/read_file.h"

namespace ngarig::fw {
namespace {

constexpr uint32_t kAllErrorClasses = 0x1FFFFFFFU;  // CAN_ERR_MASK

std::chrono::nanoseconds RealtimeNow() {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  return std::chrono::seconds(ts.tv_sec) + std::chrono::nanoseconds(ts.tv_nsec);
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// CandumpLogger

void CandumpLoggerOptions::Check() const {
  if (flush_interval < std::chrono::milliseconds{0} || flush_interval > std::chrono::milliseconds{10000})
    throw InputError("candump logger: flush_interval must be in 0..10000 ms, got " +
                     std::to_string(flush_interval.count()) + " ms");
}

CandumpLogger::CandumpLogger(std::filesystem::path path, Options options)
    : path_(std::move(path)), options_(options), last_flush_(std::chrono::steady_clock::now()) {
  options_.Check();
  const int flags = (options_.append ? O_RDWR : O_WRONLY | O_TRUNC) | O_CREAT | O_CLOEXEC;  // RDWR: the tail is read back
  fd_ = ::open(path_.c_str(), flags, 0644);
  if (fd_ < 0) {
    const int e = errno;
    throw InputError("candump logger: cannot open '" + path_.string() + "' for writing: " + std::strerror(e) +
                     " (does the directory exist and is it writable?)");
  }
  struct stat st {};
  if (::fstat(fd_, &st) != 0 || !S_ISREG(st.st_mode)) {
    ::close(fd_);
    fd_ = -1;
    throw InputError("candump logger: '" + path_.string() + "' is not a regular file");
  }
  uint64_t size = static_cast<uint64_t>(st.st_size);
  if (options_.append && size > 0) {
    // Keep whole lines only: the last '\n' in the file's last 4 KiB (a log line is < 100 bytes; a file
    // without one there is not a candump log and is left alone, as is one that cannot be read back).
    const uint64_t begin = size > 4096 ? size - 4096 : 0;
    std::string tail(static_cast<size_t>(size - begin), '\0');
    uint64_t keep = size;
    if (::pread(fd_, tail.data(), tail.size(), static_cast<off_t>(begin)) == static_cast<ssize_t>(tail.size())) {
      const size_t nl = tail.rfind('\n');
      if (nl != std::string::npos)
        keep = begin + nl + 1;
      else if (begin == 0)
        keep = 0;  // one torn line and nothing else
    }
    if (keep < size) {
      if (::ftruncate(fd_, static_cast<off_t>(keep)) == 0) {
        torn_removed_ = size - keep;
        spdlog::warn("candump logger: '{}' ended in a torn line ({} bytes, left by an interrupted run); removed it",
                     path_.string(), torn_removed_);
        size = keep;
      }
    }
  }
  committed_bytes_ = size;
}

CandumpLogger::~CandumpLogger() {
  std::lock_guard lk(mu_);
  if (fd_ >= 0) {
    WritePendingLocked();
    ::close(fd_);
  }
}

bool CandumpLogger::WritePendingLocked() {
  if (pending_.empty()) return true;
  if (!error_.empty()) {  // after a failure nothing more is written: the file stays an exact prefix
    failed_ += pending_lines_;
    pending_.clear();
    pending_lines_ = 0;
    return false;
  }
  size_t done = 0;
  int err = 0;
  while (done < pending_.size()) {
    const ssize_t n = ::pwrite(fd_, pending_.data() + done, pending_.size() - done,
                               static_cast<off_t>(committed_bytes_ + done));
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      err = n < 0 ? errno : ENOSPC;
      break;
    }
    done += static_cast<size_t>(n);
  }
  if (err == 0) {
    committed_bytes_ += pending_.size();
    lines_ += pending_lines_;
    pending_.clear();
    pending_lines_ = 0;
    return true;
  }
  // Cut the partial write back to the last whole line.
  if (done > 0 && ::ftruncate(fd_, static_cast<off_t>(committed_bytes_)) != 0)
    spdlog::error("candump logger: cutting '{}' back to its last whole line failed: {}", path_.string(),
                  std::strerror(errno));
  error_ = std::strerror(err);
  failed_ += pending_lines_;
  pending_.clear();
  pending_lines_ = 0;
  spdlog::error("candump logger: writing '{}' failed: {}; CAN traffic continues, the log ends at its last whole line "
                "and nothing more is written to it",
                path_.string(), error_);
  return false;
}

void CandumpLogger::Log(const CanFrame& frame, std::string_view iface) {
  CanFrame f = frame;
  if (f.timestamp.count() <= 0) f.timestamp = RealtimeNow();
  std::string line = FormatCandumpLogLine(f, iface);
  line += '\n';
  std::lock_guard lk(mu_);
  pending_ += line;
  ++pending_lines_;
  const auto now = std::chrono::steady_clock::now();
  if (options_.flush_interval.count() == 0 || now - last_flush_ >= options_.flush_interval) {
    WritePendingLocked();
    last_flush_ = now;
  }
}

void CandumpLogger::Flush() {
  std::lock_guard lk(mu_);
  WritePendingLocked();
  last_flush_ = std::chrono::steady_clock::now();
}

uint64_t CandumpLogger::lines_written() const {
  std::lock_guard lk(mu_);
  return lines_;
}

uint64_t CandumpLogger::failed_writes() const {
  std::lock_guard lk(mu_);
  return failed_;
}

std::string CandumpLogger::last_error() const {
  std::lock_guard lk(mu_);
  return error_;
}

bool IsCandumpIfaceName(std::string_view name) {
  if (name.empty() || name.size() > 15) return false;
  return std::none_of(name.begin(), name.end(), [](char c) {
    return std::isspace(static_cast<unsigned char>(c)) || c == '#' || c == '(' || c == '=' || c == '\0' ||
           !std::isprint(static_cast<unsigned char>(c));
  });
}

// ---------------------------------------------------------------------------------------------
// LoggingCanBus

void LoggingCanBusOptions::Check() const {
  if (!log_iface.empty() && !IsCandumpIfaceName(log_iface))
    throw InputError("logging bus: log_iface '" + log_iface +
                     "' is not a candump interface name (1..15 printable characters, no whitespace, '#', '(', '=')");
}

LoggingCanBus::LoggingCanBus(CanBus& wrapped, CandumpLogger& logger, Options options)
    : wrapped_(wrapped), logger_(logger), options_(std::move(options)) {
  options_.Check();
  iface_ = options_.log_iface.empty() ? wrapped_.Name() : options_.log_iface;
  if (!IsCandumpIfaceName(iface_))
    throw InputError("logging bus: the bus name '" + iface_ +
                     "' cannot be written to a candump log (1..15 printable characters, no whitespace, '#', '(', "
                     "'='); set LoggingCanBusOptions::log_iface, e.g. \"vcan0\"");
  // Take over the wrapped bus's configuration: the caller's view stays the same.
  const std::vector<CanFilter> filters = wrapped_.filters();
  const uint32_t mask = wrapped_.error_mask();
  if (options_.scope == LogScope::kAllTraffic) {
    wrapped_.SetFilters({});
    wrapped_.SetErrorMask(kAllErrorClasses);
  }
  SetFilters(filters);
  SetErrorMask(mask);
}

void LoggingCanBus::Send(const CanFrame& frame) {
  wrapped_.Send(frame);  // throws: nothing was sent, nothing is logged
  if (options_.log_sent) {
    CanFrame f = frame;
    f.timestamp = RealtimeNow();
    logger_.Log(f, iface_);
  }
}

std::optional<CanFrame> LoggingCanBus::ReceiveRaw(std::chrono::nanoseconds timeout, bool* filtered) {
  // kDelivered: the wrapped bus applied our filters and error mask. kAllTraffic: it accepts
  // everything, and CanBus::Receive applies them once, after logging.
  *filtered = options_.scope == LogScope::kDelivered;
  auto f = wrapped_.Receive(timeout);
  if (f && options_.log_received) logger_.Log(*f, iface_);
  return f;
}

bool LoggingCanBus::ApplyFilters(const std::vector<CanFilter>& filters) {
  if (options_.scope == LogScope::kAllTraffic) return false;
  wrapped_.SetFilters(filters);
  return true;
}

bool LoggingCanBus::ApplyErrorMask(uint32_t mask) {
  if (options_.scope == LogScope::kAllTraffic) return false;
  wrapped_.SetErrorMask(mask);
  return true;
}

// ---------------------------------------------------------------------------------------------
// Reading

std::vector<CandumpRecord> ParseCandumpLog(std::string_view text, std::string_view source) {
  std::vector<CandumpRecord> out;
  size_t line_no = 0;
  size_t pos = 0;
  while (pos < text.size()) {
    size_t end = text.find('\n', pos);
    if (end == std::string_view::npos) end = text.size();
    const std::string_view line = text.substr(pos, end - pos);
    pos = end + 1;
    ++line_no;
    try {
      if (auto rec = ParseCandumpLine(line)) out.push_back(std::move(*rec));
    } catch (const InputError& e) {
      throw InputError(std::string(source) + ":" + std::to_string(line_no) + ": " + e.what());
    }
  }
  return out;
}

std::vector<CandumpRecord> ReadCandumpLog(const std::filesystem::path& path) {
  // util::ReadWholeFile: a folder is not read as an empty log (it was: "0 frames", exit 0), nor a FIFO
  // waited on forever.
  const util::FileText f = util::ReadWholeFile(path);
  if (!f.ok()) throw InputError("candump log '" + path.string() + "' " + f.error);
  return ParseCandumpLog(f.text, path.string());
}

}  // namespace ngarig::fw
