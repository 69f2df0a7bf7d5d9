#include "ngarig/firmware_iface/candump_log.h"

#include <spdlog/spdlog.h>
#include <time.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <sstream>

#include "ngarig/firmware_iface/error.h"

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
  file_ = std::fopen(path_.c_str(), options_.append ? "ae" : "we");
  if (file_ == nullptr) {
    const int e = errno;
    throw InputError("candump logger: cannot open '" + path_.string() + "' for writing: " + std::strerror(e) +
                     " (does the directory exist and is it writable?)");
  }
}

CandumpLogger::~CandumpLogger() {
  std::lock_guard lk(mu_);
  if (file_ != nullptr) std::fclose(file_);
}

void CandumpLogger::Log(const CanFrame& frame, std::string_view iface) {
  CanFrame f = frame;
  if (f.timestamp.count() <= 0) f.timestamp = RealtimeNow();
  std::string line = FormatCandumpLogLine(f, iface);
  line += '\n';
  std::lock_guard lk(mu_);
  bool ok = std::fwrite(line.data(), 1, line.size(), file_) == line.size();
  const auto now = std::chrono::steady_clock::now();
  if (ok && (options_.flush_interval.count() == 0 || now - last_flush_ >= options_.flush_interval)) {
    ok = std::fflush(file_) == 0;
    last_flush_ = now;
  }
  if (ok) {
    ++lines_;
    return;
  }
  if (failed_++ == 0)
    spdlog::error("candump logger: writing '{}' failed: {}; CAN traffic continues but is no longer fully logged",
                  path_.string(), std::strerror(errno));
  std::clearerr(file_);
}

void CandumpLogger::Flush() {
  std::lock_guard lk(mu_);
  if (std::fflush(file_) != 0 && failed_++ == 0)
    spdlog::error("candump logger: flushing '{}' failed: {}", path_.string(), std::strerror(errno));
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
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError("cannot read candump log '" + path.string() + "': " + std::strerror(errno));
  std::ostringstream ss;
  ss << in.rdbuf();
  if (in.bad()) throw InputError("cannot read candump log '" + path.string() + "': read error");
  return ParseCandumpLog(ss.str(), path.string());
}

}  // namespace ngarig::fw
