// candump logs: CandumpLogger, LoggingCanBus (both scopes) and ReadCandumpLog.
#include "ngarig/firmware_iface/candump_log.h"

#include <gtest/gtest.h>
#include <sys/resource.h>

#include <csignal>

#include <deque>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "ngarig/firmware_iface/error.h"
#include "ngarig/test/support.h"

namespace ngarig::fw {
namespace {

using namespace std::chrono_literals;

std::string ReadAll(const std::filesystem::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

CanFrame Frame(uint32_t id, std::vector<uint8_t> p, bool ext = false) { return CanFrame::Make(id, p, ext); }

// A scripted bus: frames queued by the test come out of ReceiveRaw; sends are recorded.
// `native` makes it claim to filter natively (like the kernel), and it then really filters.
class ScriptedBus final : public CanBus {
 public:
  explicit ScriptedBus(bool native = false) : native_(native) {}
  std::string Name() const override { return "vcan0"; }
  void Send(const CanFrame& f) override {
    if (fail_send) throw CanOperationError("scripted failure", "none");
    sent.push_back(f);
  }
  std::deque<CanFrame> incoming;
  std::vector<CanFrame> sent;
  bool fail_send = false;
  int raw_reads = 0;

 protected:
  std::optional<CanFrame> ReceiveRaw(std::chrono::nanoseconds, bool* filtered) override {
    *filtered = false;
    while (!incoming.empty()) {
      CanFrame f = incoming.front();
      incoming.pop_front();
      ++raw_reads;
      if (native_ && !NativeAccept(f)) continue;  // dropped "in the kernel"
      if (f.timestamp.count() == 0) f.timestamp = std::chrono::seconds(1700000000);
      return f;
    }
    return std::nullopt;
  }
  bool ApplyFilters(const std::vector<CanFilter>& f) override {
    native_filters_ = f;
    return native_;
  }
  bool ApplyErrorMask(uint32_t m) override {
    native_mask_ = m;
    return native_;
  }

 private:
  bool NativeAccept(const CanFrame& f) const {
    if (f.error) return (f.id & native_mask_) != 0;
    if (native_filters_.empty()) return true;
    for (const auto& flt : native_filters_)
      if (flt.Matches(f)) return true;
    return false;
  }
  bool native_;
  std::vector<CanFilter> native_filters_;
  uint32_t native_mask_ = 0;
};

TEST(CandumpLogger, WritesCandumpLinesThatReadBackToTheSameFrames) {
  test::TempDir dir;
  const auto path = dir / "can.log";
  std::vector<CanFrame> frames = {Frame(0x602, {0x40, 0x41, 0x60, 0, 0, 0, 0, 0}), Frame(0x080, {}),
                                  Frame(0x18DA10F1, {1, 2, 3}, true)};
  CanFrame rtr = Frame(0x702, {});
  rtr.rtr = true;
  rtr.dlc = 1;
  frames.push_back(rtr);
  CanFrame err;
  err.error = true;
  err.id = CanErrorMask::kBusOff;
  err.dlc = 8;
  frames.push_back(err);
  for (size_t i = 0; i < frames.size(); ++i) frames[i].timestamp = std::chrono::seconds(1700000000) + i * 1500us;
  {
    CandumpLogger log(path);
    for (const auto& f : frames) log.Log(f, "can0");
    EXPECT_EQ(log.lines_written(), frames.size());
    EXPECT_EQ(log.failed_writes(), 0u);
  }
  const std::string text = ReadAll(path);
  EXPECT_EQ(text.substr(0, text.find('\n')), "(1700000000.000000) can0 602#4041600000000000");
  const auto recs = ReadCandumpLog(path);
  ASSERT_EQ(recs.size(), frames.size());
  for (size_t i = 0; i < frames.size(); ++i) {
    EXPECT_EQ(recs[i].frame, frames[i]) << i;
    EXPECT_EQ(recs[i].frame.timestamp, frames[i].timestamp) << i;
    EXPECT_EQ(recs[i].iface, "can0");
    EXPECT_TRUE(recs[i].has_timestamp);
  }
}

TEST(CandumpLogger, FlushesEveryLineByDefaultAndStampsUntimedFrames) {
  test::TempDir dir;
  CandumpLogger log(dir / "live.log");
  log.Log(Frame(0x123, {0xAB}), "vcan0");
  // Read while the logger is still open: the line is already on disk.
  const auto recs = ReadCandumpLog(dir / "live.log");
  ASSERT_EQ(recs.size(), 1u);
  EXPECT_EQ(recs[0].frame, Frame(0x123, {0xAB}));
  const auto now = std::chrono::system_clock::now().time_since_epoch();
  EXPECT_LT(std::chrono::abs(now - recs[0].frame.timestamp), 1min) << "an untimed frame gets the wall-clock time";
}

// A full disk (here: a file size limit, so the write fails with EFBIG part-way through a line): the
// file keeps whole lines only, nothing is written after the first failure (no log with holes when
// space comes back), and every line not written is counted.
TEST(CandumpLogger, AFailedWriteLeavesWholeLinesAndNothingAfterIt) {
  test::TempDir dir;
  const auto path = dir / "can.log";
  constexpr rlim_t kLimit = 1000;  // bytes; a line is ~35
  rlimit old{};
  ASSERT_EQ(::getrlimit(RLIMIT_FSIZE, &old), 0);
  if (old.rlim_max != RLIM_INFINITY && old.rlim_max < kLimit) GTEST_SKIP() << "hard RLIMIT_FSIZE below 1000 bytes";
  auto* old_handler = std::signal(SIGXFSZ, SIG_IGN);
  uint64_t written = 0, failed = 0;
  std::string error;
  {
    CandumpLogger log(path);
    rlimit lim = old;
    lim.rlim_cur = kLimit;
    ASSERT_EQ(::setrlimit(RLIMIT_FSIZE, &lim), 0);
    for (int i = 0; i < 100; ++i) log.Log(Frame(0x181, {static_cast<uint8_t>(i), 0x06, 0, 0, 0, 0}), "can0");
    ASSERT_EQ(::setrlimit(RLIMIT_FSIZE, &old), 0);  // space again: still nothing more is written
    log.Log(Frame(0x181, {0xFF}), "can0");
    written = log.lines_written();
    failed = log.failed_writes();
    error = log.last_error();
  }
  std::signal(SIGXFSZ, old_handler);
  const std::string text = ReadAll(path);
  EXPECT_LE(text.size(), kLimit);
  ASSERT_FALSE(text.empty());
  EXPECT_EQ(text.back(), '\n') << "a torn last line";
  const auto recs = ReadCandumpLog(path);  // throws on a torn line
  EXPECT_EQ(recs.size(), written);
  EXPECT_GT(written, 20u);
  EXPECT_LT(written, 100u);
  EXPECT_EQ(written + failed, 101u);
  for (size_t i = 0; i < recs.size(); ++i) EXPECT_EQ(recs[i].frame.data[0], i) << "a hole in the log at " << i;
  EXPECT_FALSE(error.empty());
}

// A process killed while writing can leave a torn last line; appending (a resumed scan) removes it
// first, so the log stays readable to its end.
TEST(CandumpLogger, AppendingRemovesATornLastLine) {
  test::TempDir dir;
  const auto path = dir / "can.log";
  {
    std::ofstream out(path);
    out << "(1700000000.000000) can0 181#01\n(1700000000.100000) can0 181#02\n(1700000000.2";
  }
  CandumpLoggerOptions o;
  o.append = true;
  {
    CandumpLogger log(path, o);
    EXPECT_EQ(log.torn_bytes_removed(), 13u);
    log.Log(Frame(0x181, {3}), "can0");
  }
  const auto recs = ReadCandumpLog(path);
  ASSERT_EQ(recs.size(), 3u);
  EXPECT_EQ(recs[2].frame.data[0], 3);
  {
    CandumpLogger log(path, o);  // a whole file: nothing removed
    EXPECT_EQ(log.torn_bytes_removed(), 0u);
  }
  EXPECT_EQ(ReadCandumpLog(path).size(), 3u);
}

// A folder given as the log is named, not read as an empty log (`ngarig canlog decode FOLDER` printed
// "0 frames" with exit 0).
TEST(ReadCandumpLog, AFolderOrAMissingFileIsNamed) {
  test::TempDir dir;
  std::filesystem::create_directories(dir / "can.log");
  for (const auto& p : {dir / "can.log", dir / "missing.log"}) {
    try {
      ReadCandumpLog(p);
      ADD_FAILURE() << p << " was read";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(p.string()), std::string::npos) << e.what();
    }
  }
}

TEST(CandumpLogger, AppendKeepsTheOldLinesAndTruncateDropsThem) {
  test::TempDir dir;
  const auto path = dir / "a.log";
  { CandumpLogger(path).Log(Frame(0x1, {1}), "can0"); }
  {
    CandumpLoggerOptions o;
    o.append = true;
    o.flush_interval = 100ms;
    CandumpLogger log(path, o);
    log.Log(Frame(0x2, {2}), "can0");
  }  // the destructor flushes
  EXPECT_EQ(ReadCandumpLog(path).size(), 2u);
  { CandumpLogger(path).Log(Frame(0x3, {3}), "can0"); }
  const auto recs = ReadCandumpLog(path);
  ASSERT_EQ(recs.size(), 1u);
  EXPECT_EQ(recs[0].frame.id, 0x3u);
}

TEST(CandumpLogger, UnwritablePathAndBadOptionsAreInputErrors) {
  test::TempDir dir;
  EXPECT_THROW(CandumpLogger(dir / "no-such-dir" / "can.log"), InputError);
  CandumpLoggerOptions o;
  o.flush_interval = -1ms;
  EXPECT_THROW(CandumpLogger(dir / "x.log", o), InputError);
}

TEST(CandumpLogger, InterfaceNamesMustFitACandumpLine) {
  EXPECT_TRUE(IsCandumpIfaceName("can0"));
  EXPECT_TRUE(IsCandumpIfaceName("virtual:rig"));
  EXPECT_FALSE(IsCandumpIfaceName(""));
  EXPECT_FALSE(IsCandumpIfaceName("sixteen-chars-xx"));
  EXPECT_FALSE(IsCandumpIfaceName("can 0"));
  EXPECT_FALSE(IsCandumpIfaceName("vcan0=can0"));
}

// kAllTraffic: the log has everything the wrapped bus carried; the caller gets only what its
// filters and error mask pass, and they are applied once (the wrapped bus accepts everything).
TEST(LoggingCanBus, AllTrafficScopeLogsEverythingAndFiltersOnce) {
  test::TempDir dir;
  ScriptedBus raw(/*native=*/true);
  CandumpLogger log(dir / "can.log");
  LoggingCanBus bus(raw, log);
  bus.SetFilters({CanFilter{0x580, 0x780}});
  bus.SetErrorMask(CanErrorMask::kBusOff);
  EXPECT_TRUE(raw.filters().empty()) << "the wrapped bus must pass everything in kAllTraffic";
  EXPECT_EQ(raw.error_mask(), 0x1FFFFFFFu);
  CanFrame ctrl;
  ctrl.error = true;
  ctrl.id = CanErrorMask::kController;
  ctrl.dlc = 8;
  raw.incoming = {Frame(0x181, {1}), ctrl, Frame(0x582, {2}), Frame(0x701, {0x05})};
  auto got = bus.Receive(0ms);  // the accepted frame behind two rejected ones
  ASSERT_TRUE(got);
  EXPECT_EQ(*got, Frame(0x582, {2}));
  EXPECT_FALSE(bus.Receive(0ms));
  bus.Send(Frame(0x602, {0x40}));
  ASSERT_EQ(raw.sent.size(), 1u);
  const auto recs = ReadCandumpLog(dir / "can.log");
  ASSERT_EQ(recs.size(), 5u);
  EXPECT_EQ(recs[0].frame, Frame(0x181, {1}));
  EXPECT_EQ(recs[1].frame, ctrl);
  EXPECT_EQ(recs[2].frame, Frame(0x582, {2}));
  EXPECT_EQ(recs[3].frame, Frame(0x701, {0x05}));
  EXPECT_EQ(recs[4].frame, Frame(0x602, {0x40}));
  EXPECT_EQ(recs[0].iface, "vcan0");
  EXPECT_EQ(bus.Name(), "vcan0");
}

// kDelivered: the filters go to the wrapped bus (natively, once); the log has what the caller got.
TEST(LoggingCanBus, DeliveredScopeHandsFiltersDownAndLogsWhatWasDelivered) {
  test::TempDir dir;
  ScriptedBus raw(/*native=*/true);
  CandumpLogger log(dir / "can.log");
  LoggingCanBusOptions o;
  o.scope = LogScope::kDelivered;
  o.log_iface = "can1";
  LoggingCanBus bus(raw, log, o);
  const std::vector<CanFilter> flt = {CanFilter{0x580, 0x780}};
  bus.SetFilters(flt);
  bus.SetErrorMask(CanErrorMask::kBusOff);
  ASSERT_EQ(raw.filters().size(), 1u);
  EXPECT_EQ(raw.filters()[0].id, 0x580u);
  EXPECT_EQ(raw.error_mask(), CanErrorMask::kBusOff);
  raw.incoming = {Frame(0x181, {1}), Frame(0x582, {2})};
  auto got = bus.Receive(0ms);
  ASSERT_TRUE(got);
  EXPECT_EQ(*got, Frame(0x582, {2}));
  const auto recs = ReadCandumpLog(dir / "can.log");
  ASSERT_EQ(recs.size(), 1u);
  EXPECT_EQ(recs[0].frame, Frame(0x582, {2}));
  EXPECT_EQ(recs[0].iface, "can1");
}

// A wrapped bus that filters only in user space (CanBus::Receive) works too, in both scopes.
TEST(LoggingCanBus, WorksOverABusWithoutNativeFilters) {
  for (LogScope scope : {LogScope::kAllTraffic, LogScope::kDelivered}) {
    test::TempDir dir;
    ScriptedBus raw(/*native=*/false);
    CandumpLogger log(dir / "can.log");
    LoggingCanBusOptions o;
    o.scope = scope;
    LoggingCanBus bus(raw, log, o);
    bus.SetFilters({CanFilter{0x123, 0x7FF}});
    raw.incoming = {Frame(0x100, {1}), Frame(0x123, {2}), Frame(0x124, {3})};
    auto got = bus.Receive(0ms);
    ASSERT_TRUE(got);
    EXPECT_EQ(*got, Frame(0x123, {2}));
    EXPECT_FALSE(bus.Receive(0ms));
    EXPECT_EQ(ReadCandumpLog(dir / "can.log").size(), scope == LogScope::kAllTraffic ? 3u : 1u);
  }
}

TEST(LoggingCanBus, TakesOverTheWrappedBusConfiguration) {
  test::TempDir dir;
  ScriptedBus raw(true);
  raw.SetFilters({CanFilter{0x181, 0x7FF}});
  raw.SetErrorMask(CanErrorMask::kDefault);
  CandumpLogger log(dir / "can.log");
  LoggingCanBus bus(raw, log);
  ASSERT_EQ(bus.filters().size(), 1u);
  EXPECT_EQ(bus.filters()[0].id, 0x181u);
  EXPECT_EQ(bus.error_mask(), CanErrorMask::kDefault);
}

TEST(LoggingCanBus, FailedSendIsNotLoggedAndSendOnlyOrReceiveOnlyLogging) {
  test::TempDir dir;
  ScriptedBus raw;
  CandumpLogger log(dir / "can.log");
  LoggingCanBusOptions o;
  o.log_received = false;
  LoggingCanBus bus(raw, log, o);
  raw.fail_send = true;
  EXPECT_THROW(bus.Send(Frame(0x1, {1})), CanOperationError);
  raw.fail_send = false;
  bus.Send(Frame(0x2, {2}));
  raw.incoming = {Frame(0x3, {3})};
  EXPECT_TRUE(bus.Receive(0ms));
  const auto recs = ReadCandumpLog(dir / "can.log");
  ASSERT_EQ(recs.size(), 1u);
  EXPECT_EQ(recs[0].frame.id, 0x2u);
}

TEST(LoggingCanBus, RejectsANameThatCannotBeLogged) {
  test::TempDir dir;
  class LongName final : public CanBus {
   public:
    std::string Name() const override { return "virtual:a-long-channel"; }
    void Send(const CanFrame&) override {}

   protected:
    std::optional<CanFrame> ReceiveRaw(std::chrono::nanoseconds, bool*) override { return std::nullopt; }
  } raw;
  CandumpLogger log(dir / "can.log");
  EXPECT_THROW(LoggingCanBus(raw, log), InputError);
  LoggingCanBusOptions o;
  o.log_iface = "vcan0";
  EXPECT_NO_THROW(LoggingCanBus(raw, log, o));
  o.log_iface = "bad name";
  EXPECT_THROW(LoggingCanBus(raw, log, o), InputError);
}

TEST(ReadCandumpLog, ReportsTheFileAndLineOfABadLine) {
  test::TempDir dir;
  const auto path = dir / "bad.log";
  std::ofstream(path) << "# a comment\n(1700000000.000001) can0 123#00\n\n(1700000000.000002) can0 123#0G\n";
  try {
    ReadCandumpLog(path);
    FAIL() << "a bad line was accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(path.string() + ":4:"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("non-hex data"), std::string::npos) << e.what();
  }
  EXPECT_THROW(ReadCandumpLog(dir / "missing.log"), InputError);
}

TEST(ReadCandumpLog, HandlesCrLfAndAMissingFinalNewline) {
  const auto recs = ParseCandumpLog("(1.000001) can0 001#01\r\n(2.000002) can0 002#02", "mem");
  ASSERT_EQ(recs.size(), 2u);
  EXPECT_EQ(recs[1].frame.id, 0x2u);
  EXPECT_EQ(recs[1].frame.timestamp, std::chrono::seconds(2) + 2us);
  EXPECT_TRUE(ParseCandumpLog("", "mem").empty());
}

// Found by fuzz_candump_log: a timestamp past 2262 overflowed the nanosecond count (UB) and
// formatted back as a negative time.
TEST(ReadCandumpLog, RejectsTimestampsBeyondTheNanosecondRange) {
  try {
    ParseCandumpLog("(9700000000.123456) vcan0 602#00", "mem");
    FAIL() << "accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("mem:1: "), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("out of range"), std::string::npos) << e.what();
  }
  const auto last = ParseCandumpLog("(9223372035.999999) vcan0 602#00", "mem");
  ASSERT_EQ(last.size(), 1u);
  EXPECT_EQ(FormatCandumpLogLine(last[0].frame, "vcan0"), "(9223372035.999999) vcan0 602#00");
}

// The real drive excerpts in tests/data, read as whole files.
TEST(ReadCandumpLog, ReadsTheRealDriveExcerptFiles) {
  const auto dir = test::DataDir() / "canopen_cia402_trace_excerpts";
  const auto ros2 = ReadCandumpLog(dir / "ros2_canopen_issue214_candump_excerpt.txt");
  ASSERT_EQ(ros2.size(), 9u);
  EXPECT_EQ(ros2[0].frame, Frame(0x080, {}));
  EXPECT_EQ(ros2[1].frame, Frame(0x215, {0x00, 0x01, 0x00}));
  EXPECT_EQ(ros2[5].frame, Frame(0x715, {0x7F}));  // heartbeat, pre-operational
  for (const auto& r : ros2) {
    EXPECT_EQ(r.iface, "can0");
    EXPECT_FALSE(r.has_timestamp);
  }
  const auto zlac = ReadCandumpLog(dir / "ros_canopen_issue408_zlac8030_candump_excerpt.txt");
  ASSERT_EQ(zlac.size(), 10u);
  EXPECT_EQ(zlac[0].frame, Frame(0x602, {0x40, 0x71, 0x60, 0, 0, 0, 0, 0}));  // SDO upload 0x6071
  EXPECT_EQ(zlac[1].frame, Frame(0x582, {0x4B, 0x71, 0x60, 0, 0, 0, 0, 0}));
  EXPECT_EQ(zlac[3].frame, Frame(0x000, {0x01, 0x02}));  // NMT start node 2
  EXPECT_EQ(zlac[5].frame, Frame(0x382, {0x70, 0x06, 0, 0, 0, 0}));
  // The maxon EPOS excerpt is a table, not candump output: rejected with its line number.
  try {
    ReadCandumpLog(dir / "machinekit_issue589_maxon_epos_enable.txt");
    FAIL() << "the table was read as candump";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("machinekit_issue589_maxon_epos_enable.txt:4:"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace ngarig::fw
