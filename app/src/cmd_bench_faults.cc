// ngarig bench faults [--seeds N] [--rows NAME,GROUP,...] [--jobs J] [--timeout-s S] [--out DIR] [--json FILE]
// The fault matrix (issue #22): every fault the simulated stack offers — the drive's (--sim-faults), the
// virtual bus's both ways (loss, delay, reorder, corruption, bus-off for good and for a while), the test
// camera's, SIGINT / SIGTERM / SIGKILL at a random moment and a write limit — each x seeds, each a real
// `ngarig scan --sim --camera test` process (fork + exec of this program), then judged from what it left:
// exit status, the motor's stop on the wire (the drive's last statusword in can.log), the session (every
// listed frame decodes, no temporaries, no unlisted files) and `--resume` (which must complete the
// session without losing a frame that was there). Figures, not a test: it always exits 0 when it ran;
// tests/app/bench_faults_test.py asserts the targets on a subset, docs/testing.md has the table.
#include <fcntl.h>
#include <fmt/format.h>
#include <signal.h>
#include <spdlog/spdlog.h>
#include <sys/prctl.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <functional>
#include <iostream>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "command.h"
#include "ngarig/acquisition/errors.h"
#include "ngarig/acquisition/session.h"
#include "ngarig/app/cli.h"
#include "ngarig/firmware_iface/can_frame.h"
#include "ngarig/firmware_iface/candump_log.h"
#include "ngarig/firmware_iface/canopen.h"
#include "ngarig/firmware_iface/cia402.h"
#include "ngarig/util/atomic_write.h"
#include "ngarig/util/read_file.h"

namespace ngarig::app {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;
using Clock = std::chrono::steady_clock;

constexpr int kViews = 20;      // the default scan: 20 views of 18 deg
constexpr int kNode = 1;        // the default drive node
constexpr double kScanS = 21;   // a clean simulated scan takes ~21 s (homing + 20 moves and settles)

// What one case does to the scan.
struct Plan {
  json sim_faults;              // the --sim-faults file's content (null: none)
  std::string camera = "test";  // --camera
  int signal = 0;               // sent at signal_at_s after the start (0: none)
  double signal_at_s = 0;
  uint64_t write_limit_bytes = 0;  // RLIMIT_FSIZE of the scan (0: none); SIGXFSZ ignored -> EFBIG
  std::string what;             // the case in words ("fault_at_ms 7345")
};

struct Row {
  std::string name, group, description;
  std::function<Plan(std::mt19937_64&)> make;
};

double Uniform(std::mt19937_64& rng, double lo, double hi) { return std::uniform_real_distribution<double>(lo, hi)(rng); }
int UniformInt(std::mt19937_64& rng, int lo, int hi) { return std::uniform_int_distribution<int>(lo, hi)(rng); }

Plan DrivePlan(json faults) {
  Plan p;
  p.what = faults.dump();
  p.sim_faults = std::move(faults);
  return p;
}

Plan BusPlan(const char* direction, json bus, std::mt19937_64& rng) {
  bus["seed"] = rng() >> 1;
  json f;
  if (std::string(direction) == "both") {
    f["bus_to_master"] = bus;
    bus["seed"] = rng() >> 1;
    f["bus_to_drive"] = bus;
  } else {
    f[direction] = bus;
  }
  Plan p;
  p.what = f.dump();
  p.sim_faults = std::move(f);
  return p;
}

// A random time in [lo_s, hi_s] s, in ms.
long long RandomMs(std::mt19937_64& g, double lo_s, double hi_s) { return std::llround(Uniform(g, lo_s, hi_s) * 1000); }

void AddDriveRows(std::vector<Row>& r) {
  const auto ms = RandomMs;
  // The drive (SimDriveFaults, docs/sim-drive.md). Times are drive time since power-on (~ the scan's start).
  r.push_back({"none", "drive", "no fault", [](std::mt19937_64&) { return Plan{}; }});
  r.push_back({"refuse-enable-stay", "drive", "enable operation ignored (stays switched on)", [](std::mt19937_64&) {
                 return DrivePlan({{"refuse_enable", "stay_switched_on"}});
               }});
  r.push_back({"refuse-enable-fault", "drive", "enable operation -> EMCY 0x3220 and Fault", [](std::mt19937_64&) {
                 return DrivePlan({{"refuse_enable", "fault"}});
               }});
  r.push_back({"fault", "drive", "Fault (EMCY 0x2310) at a random time", [ms](std::mt19937_64& g) {
                 return DrivePlan({{"fault_at_ms", ms(g, 1, kScanS)}});
               }});
  r.push_back({"overload", "drive", "speed capped -> following error", [](std::mt19937_64& g) {
                 return DrivePlan({{"overload_max_velocity_counts_s", std::llround(Uniform(g, 500, 20000))}});
               }});
  r.push_back({"stall", "drive", "the shaft stops dead at a random time", [ms](std::mt19937_64& g) {
                 return DrivePlan({{"stall_at_ms", ms(g, 1, kScanS)}});
               }});
  r.push_back({"reboot-setpoint", "drive", "reboot as the Nth set-point is accepted", [](std::mt19937_64& g) {
                 return DrivePlan({{"reboot_at_setpoint", UniformInt(g, 1, kViews)}});
               }});
  r.push_back({"reboot-time", "drive", "reboot at a random time", [ms](std::mt19937_64& g) {
                 return DrivePlan({{"reboot_at_ms", ms(g, 0.5, kScanS)}});
               }});
  r.push_back({"heartbeat-stops", "drive", "the drive's heartbeat stops for good", [ms](std::mt19937_64& g) {
                 return DrivePlan({{"heartbeat_stops_at_ms", ms(g, 0.5, kScanS - 1)}});
               }});
  r.push_back({"slow-sdo", "drive", "every SDO answered 20..600 ms late", [](std::mt19937_64& g) {
                 return DrivePlan({{"sdo_latency_ms", UniformInt(g, 20, 600)}});
               }});
  r.push_back({"homing-error", "drive", "homing ends in a homing error", [](std::mt19937_64&) {
                 return DrivePlan({{"homing_error", true}});
               }});
  r.push_back({"sdo-silent", "drive", "the SDO server goes silent after set-point N", [](std::mt19937_64& g) {
                 return DrivePlan({{"sdo_silent_after_setpoint", UniformInt(g, 1, kViews)}});
               }});
  r.push_back({"sdo-abort", "drive", "SDO access to 0x6041 aborted after set-point N", [](std::mt19937_64& g) {
                 return DrivePlan({{"sdo_abort_index", 0x6041}, {"sdo_abort_after_setpoint", UniformInt(g, 1, kViews)}});
               }});
}

void AddBusRows(std::vector<Row>& r) {
  const auto ms = RandomMs;
  // The virtual bus (VirtualBusFaults) in each direction.
  for (const double rate : {0.001, 0.01, 0.05}) {
    const std::string pct = rate == 0.001 ? "0.1" : rate == 0.01 ? "1" : "5";
    r.push_back({"loss-to-master-" + pct, "bus", pct + " % of the drive's frames lost", [rate](std::mt19937_64& g) {
                   return BusPlan("bus_to_master", {{"drop_rate", rate}}, g);
                 }});
    r.push_back({"loss-to-drive-" + pct, "bus", pct + " % of ngarig's frames lost", [rate](std::mt19937_64& g) {
                   return BusPlan("bus_to_drive", {{"drop_rate", rate}}, g);
                 }});
  }
  r.push_back({"delay", "bus", "every frame 2..40 ms late (+ jitter), both ways", [](std::mt19937_64& g) {
                 return BusPlan("both", {{"delay_ms", UniformInt(g, 2, 40)}, {"jitter_ms", UniformInt(g, 0, 20)}}, g);
               }});
  r.push_back({"reorder", "bus", "2 % of frames swapped with the next, both ways", [](std::mt19937_64& g) {
                 return BusPlan("both", {{"reorder_rate", 0.02}}, g);
               }});
  r.push_back({"corrupt", "bus", "1 % of frames with one payload bit flipped, both ways", [](std::mt19937_64& g) {
                 return BusPlan("both", {{"corrupt_rate", 0.01}}, g);
               }});
  r.push_back({"bus-off-transient", "bus", "the channel bus-off for 50..500 ms at a random time", [ms](std::mt19937_64& g) {
                 json f;
                 f["bus_off"] = {{"at_ms", ms(g, 0.5, kScanS)}, {"for_ms", UniformInt(g, 50, 500)}};
                 return DrivePlan(f);
               }});
  r.push_back({"bus-off-permanent", "bus", "the channel bus-off for good at a random time", [ms](std::mt19937_64& g) {
                 json f;
                 f["bus_off"] = {{"at_ms", ms(g, 0.5, kScanS)}};
                 return DrivePlan(f);
               }});
}

void AddCameraRows(std::vector<Row>& r) {
  // The test camera (acq::CameraFault).
  for (const char* kind : {"black", "saturated", "frozen", "blurred", "wrong_size", "unplugged"}) {
    r.push_back({std::string("camera-") + kind, "camera", std::string("camera fault ") + kind + " at a random view",
                 [kind](std::mt19937_64& g) {
                   Plan p;
                   const int view = UniformInt(g, 0, kViews - 1);
                   std::string spec = fmt::format("{}@{}", kind, view);
                   if (std::string(kind) != "unplugged") spec += fmt::format("x{}", UniformInt(g, 1, 4));
                   p.camera = "test:" + spec;
                   p.what = p.camera;
                   return p;
                 }});
  }
}

void AddSignalAndDiskRows(std::vector<Row>& r) {
  // Signals at a random moment, and a write limit (the disk-full path: writes fail with EFBIG).
  for (const int sig : {SIGINT, SIGTERM, SIGKILL}) {
    const std::string name = sig == SIGINT ? "sigint" : sig == SIGTERM ? "sigterm" : "sigkill";
    r.push_back({name, "signal", "sent at a random moment of the scan", [sig, name](std::mt19937_64& g) {
                   Plan p;
                   p.signal = sig;
                   p.signal_at_s = Uniform(g, 0.2, kScanS);
                   p.what = fmt::format("{} at {:.2f} s", name, p.signal_at_s);
                   return p;
                 }});
  }
  r.push_back({"write-limit", "disk", "files limited to 4..40 KiB (RLIMIT_FSIZE: writes fail with EFBIG)",
               [](std::mt19937_64& g) {
                 Plan p;
                 p.write_limit_bytes = static_cast<uint64_t>(UniformInt(g, 4, 40)) * 1024;
                 p.what = fmt::format("RLIMIT_FSIZE {} KiB", p.write_limit_bytes / 1024);
                 return p;
               }});
}

std::vector<Row> AllRows() {
  std::vector<Row> r;
  AddDriveRows(r);
  AddBusRows(r);
  AddCameraRows(r);
  AddSignalAndDiskRows(r);
  return r;
}

// ---- one child process ----

struct ChildResult {
  int exit_code = -1;  // -1 when it ended by a signal
  int term_signal = 0;
  bool hung = false;   // killed by the bench after the timeout
  double seconds = 0;
};

ChildResult RunChild(const std::vector<std::string>& args, const fs::path& log, int signal, double signal_at_s,
                     uint64_t write_limit_bytes, double timeout_s) {
  std::vector<std::string> argv_store = args;
  std::vector<char*> argv;
  for (auto& s : argv_store) argv.push_back(s.data());
  argv.push_back(nullptr);
  const std::string log_path = log.string();
  const auto start = Clock::now();
  const pid_t pid = ::fork();
  if (pid < 0) throw std::runtime_error(std::string("bench faults: fork: ") + std::strerror(errno));
  if (pid == 0) {  // the child: only async-signal-safe calls until exec
    ::prctl(PR_SET_PDEATHSIG, SIGKILL);  // the bench killed: its scans go with it
    const int fd = ::open(log_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    if (fd >= 0) {
      ::dup2(fd, 1);
      ::dup2(fd, 2);
    }
    const int null_fd = ::open("/dev/null", O_RDONLY);
    if (null_fd >= 0) ::dup2(null_fd, 0);
    if (write_limit_bytes > 0) {
      ::signal(SIGXFSZ, SIG_IGN);  // the write fails with EFBIG, as a full disk fails with ENOSPC
      rlimit rl{static_cast<rlim_t>(write_limit_bytes), static_cast<rlim_t>(write_limit_bytes)};
      ::setrlimit(RLIMIT_FSIZE, &rl);
    }
    ::execv("/proc/self/exe", argv.data());
    ::_exit(127);
  }
  ChildResult r;
  bool signalled = false;
  int status = 0;
  for (;;) {
    const pid_t w = ::waitpid(pid, &status, WNOHANG);
    if (w == pid) break;
    const double t = std::chrono::duration<double>(Clock::now() - start).count();
    if (signal != 0 && !signalled && t >= signal_at_s) {
      ::kill(pid, signal);
      signalled = true;
    }
    if (t > timeout_s && !r.hung) {
      r.hung = true;
      ::kill(pid, SIGKILL);
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  r.seconds = std::chrono::duration<double>(Clock::now() - start).count();
  if (WIFEXITED(status)) r.exit_code = WEXITSTATUS(status);
  if (WIFSIGNALED(status)) r.term_signal = WTERMSIG(status);
  return r;
}

// ---- judging what a run left ----

struct WireVerdict {
  bool readable = true;
  std::string error;
  bool enabled_ever = false;  // the drive reported "operation enabled" at some point
  std::optional<uint16_t> last_statusword;
};

WireVerdict JudgeWire(const fs::path& can_log) {
  WireVerdict v;
  std::error_code ec;
  if (!fs::exists(can_log, ec)) {
    v.readable = false;
    v.error = "no can.log";
    return v;
  }
  try {
    for (const auto& rec : fw::ReadCandumpLog(can_log)) {
      if (auto sw = fw::StatuswordInFrame(rec.frame, kNode)) {
        v.last_statusword = sw;
        if (fw::DecodeStatusword(*sw) == fw::DriveState::kOperationEnabled) v.enabled_ever = true;
      }
    }
  } catch (const std::exception& e) {
    v.readable = false;
    v.error = e.what();
  }
  return v;
}

struct SessionVerdict {
  bool exists = false;    // session.json is there
  bool intact = true;
  std::string problem;
  bool complete = false;
  int good_views = 0;
  int temporaries = 0;  // ".NAME.tmp-*" files (allowed only after a SIGKILL, until the resume)
  std::map<std::string, std::string> frames;  // file -> bytes (good object and background views)
};

// A file's bytes (util::ReadWholeFile); empty when it cannot be read.
std::string ReadBytes(const fs::path& p) { return util::ReadWholeFile(p).text; }

// `killed`: the process died by SIGKILL, which may leave a temporary beside a file it was writing
// (documented: a crash leaves the old file and at most a temporary, which a resume removes); any other
// run must leave none.
SessionVerdict JudgeSession(const fs::path& dir, bool killed) {
  SessionVerdict v;
  std::error_code ec;
  // Temporaries left anywhere in the folder.
  for (auto it = fs::recursive_directory_iterator(dir, ec); !ec && it != fs::recursive_directory_iterator(); it.increment(ec)) {
    const std::string name = it->path().filename().string();
    if (name.find(".tmp-") != std::string::npos) {
      ++v.temporaries;
      if (killed) continue;
      v.intact = false;
      v.problem = "temporary left: " + fs::relative(it->path(), dir).string();
      return v;
    }
  }
  if (!fs::exists(dir / acq::kSessionFileName, ec)) {
    if (!acq::IsUnstartedSessionFolder(dir)) {
      v.intact = false;
      v.problem = "no session.json, yet more than a CAN log in the folder";
    }
    return v;
  }
  v.exists = true;
  acq::Session s;
  try {
    acq::SessionLoadOptions lo;
    lo.check_files = true;
    lo.decode_images = true;
    s = acq::LoadSession(dir, lo);
  } catch (const std::exception& e) {
    v.intact = false;
    v.problem = std::string("session does not load: ") + e.what();
    return v;
  }
  v.complete = s.status == acq::SessionStatus::kComplete;
  v.good_views = s.GoodViews(acq::Pass::kObject);
  std::set<std::string> listed;
  for (const auto* views : {&s.views, &s.background})
    for (const auto& r : *views) {
      if (!r.file.empty()) listed.insert(fs::path(r.file).lexically_normal().string());
      if (!r.meta_file.empty()) listed.insert(fs::path(r.meta_file).lexically_normal().string());
      if (r.status == acq::ViewStatus::kOk && !r.file.empty()) v.frames[r.file] = ReadBytes(dir / r.file);
    }
  for (const char* sub : {"frames", "background"}) {
    if (!fs::is_directory(dir / sub, ec)) continue;
    for (const auto& e : fs::directory_iterator(dir / sub, ec)) {
      const std::string rel = fs::relative(e.path(), dir).lexically_normal().string();
      if (!listed.count(rel)) {
        v.intact = false;
        v.problem = "unlisted file: " + rel;
        return v;
      }
    }
  }
  return v;
}

struct CaseResult {
  std::string row, group;
  int seed = 0;
  std::string what;
  ChildResult scan;
  bool killed = false;  // ended by the SIGKILL the case sent (no stop can be asked of it)
  bool crashed = false; // ended by a signal the case did not send, or abort/segfault exit codes
  WireVerdict wire;
  bool stop_checked = false, stop_confirmed = false;
  bool wire_unrecorded = false;  // the CAN log could not be written (the scan says so and stops)
  bool truth_checked = false, truth_stopped = false;  // the sim drive's ground truth at exit (not the bus)
  bool said_unconfirmed = false;  // the scan said it could not confirm the stop
  bool claim_checked = false, claim_honest = true;  // "motor stopped" said only when the wire shows it
  SessionVerdict session;
  bool resume_needed = false, resume_ok = false;
  ChildResult resume;
  std::string resume_problem;
  int lost_frames = 0;
  std::string first_error;  // the scan's first error line
};

std::string FirstErrorLine(const std::string& log_text) {
  std::istringstream in(log_text);
  for (std::string line; std::getline(in, line);)
    if (line.find("[error]") != std::string::npos || line.find("error:") != std::string::npos) return line;
  return "";
}

struct FaultArgs {
  int seeds = 20;
  std::string rows = "all";
  int jobs = 10;
  double timeout_s = 150;
  std::string out, json;
  uint64_t first_seed = 1;
};

// The stop on the wire, the scan's own claim about it and the sim drive's ground truth at exit.
void JudgeStop(CaseResult& c, const fs::path& session, const std::string& text) {
  // The stop on the wire, where the process lived to stop it and the drive had been enabled.
  c.wire = JudgeWire(session / "can.log");
  // Where the CAN log itself could not be written (the write-limit row), it ends before the stop: the
  // wire went unrecorded, which the scan reports (exit 1); nothing can be judged from it.
  c.wire_unrecorded = text.find("candump logger: writing") != std::string::npos;
  if (!c.killed && !c.scan.hung && c.wire.enabled_ever && !c.wire_unrecorded) {
    c.stop_checked = true;
    c.stop_confirmed = c.wire.last_statusword && fw::PowerStageOff(*c.wire.last_statusword);
    c.claim_checked = true;
    const bool claims = text.find("motor stopped") != std::string::npos || text.find("motor was stopped") != std::string::npos ||
                        text.find("motor has been stopped") != std::string::npos;
    const bool doubts = text.find("could not confirm") != std::string::npos;
    c.claim_honest = c.stop_confirmed || !claims || doubts;
    c.said_unconfirmed = doubts;
  }
  // The drive's ground truth once ngarig let go (ngarig scan --sim logs it): power stage off, shaft still.
  if (const auto at = text.find("sim drive at exit (ground truth"); at != std::string::npos && !c.killed) {
    const auto st = text.find("state=", at), vel = text.find(" velocity_counts_s=", at);
    if (st != std::string::npos && vel != std::string::npos && st < vel) {
      const std::string state = text.substr(st + 6, vel - st - 6);
      const double v = std::atof(text.c_str() + vel + 19);
      c.truth_checked = true;
      c.truth_stopped = std::abs(v) < 1.0 && state != "Operation enabled" && state != "Quick stop active" &&
                        state != "Fault reaction active";
    }
  }
}

// Resume: complete an intact, incomplete session with the plain simulated stack (the fault gone, as after a
// repair), and count the frames it lost.
void ResumeAndJudge(CaseResult& c, const fs::path& session, const fs::path& dir, const FaultArgs& a) {
  if (c.session.intact && !c.session.complete) {
    c.resume_needed = true;
    std::vector<std::string> r = {"ngarig", "--log-level", "info", "scan", "--sim", "--camera", "test"};
    if (c.session.exists)
      r.insert(r.end(), {"--resume", session.string()});
    else
      r.insert(r.end(), {"--out", session.string()});  // a start that failed before session.json: the same --out
    c.resume = RunChild(r, dir / "resume.log", 0, 0, 0, a.timeout_s);
    const SessionVerdict after = JudgeSession(session, false);
    if (c.resume.exit_code != 0) {
      // What the resume said, so that a failure in CI explains itself (the case folder may be gone).
      const std::string said = FirstErrorLine(ReadBytes(dir / "resume.log"));
      c.resume_problem = fmt::format("exit {}{}{}{}", c.resume.exit_code, c.resume.hung ? " (hung)" : "",
                                     said.empty() ? "" : ": ", said);
    } else if (!after.intact)
      c.resume_problem = after.problem;
    else if (!after.complete || after.good_views != kViews)
      c.resume_problem = fmt::format("not complete ({} good views)", after.good_views);
    c.resume_ok = c.resume_problem.empty();
    for (const auto& [file, bytes] : c.session.frames) {
      auto it = after.frames.find(file);
      if (it == after.frames.end() || it->second != bytes) ++c.lost_frames;
    }
    if (c.resume_ok && after.good_views < kViews) c.lost_frames += kViews - after.good_views;
  } else if (c.session.complete && c.session.good_views != kViews) {
    c.lost_frames += kViews - c.session.good_views;
  }
}

CaseResult RunCase(const Row& row, int seed, const fs::path& work, const FaultArgs& a) {
  CaseResult c;
  c.row = row.name;
  c.group = row.group;
  c.seed = seed;
  std::seed_seq sq{static_cast<uint64_t>(std::hash<std::string>{}(row.name)), static_cast<uint64_t>(seed)};
  std::mt19937_64 rng(sq);
  const Plan p = row.make(rng);
  c.what = p.what.empty() ? "-" : p.what;
  const fs::path dir = work / fmt::format("{}-{}", row.name, seed);
  fs::remove_all(dir);
  fs::create_directories(dir);
  const fs::path session = dir / "session";
  std::vector<std::string> args = {"ngarig", "--log-level", "info", "scan", "--sim", "--camera", p.camera, "--out",
                                   session.string()};
  if (!p.sim_faults.is_null()) {
    const fs::path f = dir / "faults.json";
    util::WriteFileAtomic(f, p.sim_faults.dump(2) + "\n");
    args.insert(args.end(), {"--sim-faults", f.string()});
  }
  const fs::path log = dir / "scan.log";
  c.scan = RunChild(args, log, p.signal, p.signal_at_s, p.write_limit_bytes, a.timeout_s);
  c.killed = p.signal == SIGKILL && c.scan.term_signal == SIGKILL && !c.scan.hung;
  c.crashed = !c.scan.hung && ((c.scan.term_signal != 0 && c.scan.term_signal != p.signal) || c.scan.exit_code == 134 ||
                               c.scan.exit_code == 139 || c.scan.exit_code == 127);
  const std::string text = ReadBytes(log);
  c.first_error = FirstErrorLine(text);
  JudgeStop(c, session, text);
  c.session = JudgeSession(session, c.killed);
  if (c.session.complete && c.session.temporaries > 0) {  // nothing will resume it to clear them
    c.session.intact = false;
    c.session.problem = "a temporary left in a complete session";
  }
  ResumeAndJudge(c, session, dir, a);
  return c;
}

std::string ExitName(const ChildResult& r) {
  if (r.hung) return "hang";
  if (r.term_signal != 0) return fmt::format("sig{}", r.term_signal);
  return std::to_string(r.exit_code);
}

json CaseJson(const CaseResult& c) {
  json j;
  j["row"] = c.row;
  j["group"] = c.group;
  j["seed"] = c.seed;
  j["fault"] = c.what;
  j["exit"] = ExitName(c.scan);
  j["seconds"] = c.scan.seconds;
  j["hung"] = c.scan.hung;
  j["crashed"] = c.crashed;
  j["killed"] = c.killed;
  j["stop_checked"] = c.stop_checked;
  j["stop_confirmed"] = c.stop_confirmed;
  j["wire_unrecorded"] = c.wire_unrecorded;
  j["truth_checked"] = c.truth_checked;
  j["truth_stopped"] = c.truth_stopped;
  j["said_unconfirmed"] = c.said_unconfirmed;
  if (c.wire.last_statusword) j["last_statusword"] = fmt::format("0x{:04X}", *c.wire.last_statusword);
  if (!c.wire.readable) j["can_log_problem"] = c.wire.error;
  j["claim_honest"] = c.claim_honest;
  j["session_intact"] = c.session.intact;
  if (!c.session.problem.empty()) j["session_problem"] = c.session.problem;
  j["session_complete"] = c.session.complete;
  j["temporaries_after_kill"] = c.session.temporaries;
  j["resume_needed"] = c.resume_needed;
  j["resume_ok"] = c.resume_ok;
  if (!c.resume_problem.empty()) j["resume_problem"] = c.resume_problem;
  j["lost_frames"] = c.lost_frames;
  if (!c.first_error.empty()) j["first_error"] = c.first_error;
  return j;
}

// The rows --rows names (all, names, groups); an unknown name is bad input.
std::vector<Row> SelectRows(const FaultArgs& a) {
  std::vector<Row> rows;
  std::set<std::string> wanted;
  {
    std::stringstream ss(a.rows);
    for (std::string t; std::getline(ss, t, ',');)
      if (!t.empty()) wanted.insert(t);
  }
  std::set<std::string> matched;
  for (auto& r : AllRows())
    if (wanted.count("all") || wanted.count(r.name) || wanted.count(r.group)) {
      matched.insert(r.name);
      matched.insert(r.group);
      rows.push_back(std::move(r));
    }
  for (const auto& w : wanted)
    if (w != "all" && !matched.count(w)) {
      std::string known;
      for (const auto& r : AllRows()) known += (known.empty() ? "" : ", ") + r.name;
      throw acq::InputError(fmt::format("ngarig bench faults --rows: no row or group '{}' (groups: drive, bus, camera, "
                                        "signal, disk; rows: {})",
                                        w, known));
    }
  return rows;
}

// Every row x seed, a.jobs at a time, each line printed as it ends.
std::vector<CaseResult> RunCases(const std::vector<Row>& rows, const FaultArgs& a, const fs::path& work) {
  struct Job {
    const Row* row;
    int seed;
  };
  std::vector<Job> jobs;
  for (int s = 0; s < a.seeds; ++s)
    for (const auto& r : rows) jobs.push_back({&r, static_cast<int>(a.first_seed) + s});
  std::cout << fmt::format("bench faults: {} rows x {} seeds = {} scans ({} at a time, each ~{:.0f} s of simulated rig "
                           "in real time) -> {}\n",
                           rows.size(), a.seeds, jobs.size(), a.jobs, kScanS, work.string())
            << std::flush;
  std::vector<CaseResult> results(jobs.size());
  std::atomic<size_t> next{0}, done{0};
  std::mutex print_mu;
  auto worker = [&] {
    for (size_t i; (i = next++) < jobs.size();) {
      results[i] = RunCase(*jobs[i].row, jobs[i].seed, work, a);
      const CaseResult& c = results[i];
      std::lock_guard lk(print_mu);
      const size_t n = ++done;
      std::cout << fmt::format("[{:>4}/{}] {:<20} seed {:>2}  exit {:<5} stop {:<3} session {:<6} resume {:<4} lost {}  {}\n", n,
                               jobs.size(), c.row, c.seed, ExitName(c.scan),
                               !c.stop_checked ? "-" : c.stop_confirmed ? "yes" : "NO",
                               c.session.intact ? "ok" : "BROKEN",
                               !c.resume_needed ? "-" : c.resume_ok ? "ok" : "FAIL", c.lost_frames, c.what)
                << std::flush;
    }
  };
  std::vector<std::thread> pool;
  for (int t = 0; t < std::max(1, a.jobs); ++t) pool.emplace_back(worker);
  for (auto& t : pool) t.join();

  return results;
}

struct FaultTotals {
  size_t crashes = 0, hangs = 0, lost = 0, stops_missing = 0, broken = 0, resume_failed = 0, dishonest = 0;
  size_t stops_by_drive = 0, truth_missing = 0;
  std::string missing_rows;
};

// The table, one line per row, and the totals against the targets.
FaultTotals PrintRowTable(const std::vector<Row>& rows, const std::vector<CaseResult>& results, const FaultArgs& a) {
  FaultTotals t;
  // The table: one line per row.
  std::cout << "\nbench faults: " << a.seeds << " seed(s) per row\n"
            << fmt::format("{:<20} {:<7} {:<22} {:>5} {:>5} {:>9} {:>7} {:>7} {:>9} {:>9} {:>5}  {}\n", "row", "group",
                           "exit statuses", "crash", "hang", "stop wire", "truth", "claims", "intact", "resume", "lost",
                           "fault");
  auto& [crashes, hangs, lost, stops_missing, broken, resume_failed, dishonest, stops_by_drive, truth_missing, missing_rows] = t;
  for (const auto& r : rows) {
    std::map<std::string, int> exits;
    int crash = 0, hang = 0, stop_n = 0, stop_ok = 0, claim_n = 0, claim_ok = 0, intact = 0, n = 0, res_n = 0, res_ok = 0,
        lost_r = 0, truth_n = 0, truth_ok = 0, by_drive = 0;
    for (const auto& c : results) {
      if (c.row != r.name) continue;
      ++n;
      ++exits[ExitName(c.scan)];
      crash += c.crashed;
      hang += c.scan.hung || c.resume.hung;
      if (c.stop_checked) ++stop_n, stop_ok += c.stop_confirmed;
      if (c.truth_checked) ++truth_n, truth_ok += c.truth_stopped;
      // Where the bus is down for good no frame reaches the wire: the stop is the drive's own supervision
      // (ngarig's heartbeat stops), which the sim's truth shows, and ngarig must say it could not confirm.
      if (c.stop_checked && !c.stop_confirmed && r.name == "bus-off-permanent" && c.truth_stopped && c.said_unconfirmed)
        ++by_drive;
      if (c.claim_checked) ++claim_n, claim_ok += c.claim_honest;
      intact += c.session.intact;
      if (c.resume_needed) ++res_n, res_ok += c.resume_ok;
      lost_r += c.lost_frames;
    }
    std::string ex;
    for (const auto& [k, v] : exits) ex += fmt::format("{}{}x{}", ex.empty() ? "" : " ", k, v);
    std::cout << fmt::format("{:<20} {:<7} {:<22} {:>5} {:>5} {:>9} {:>7} {:>7} {:>9} {:>9} {:>5}  {}\n", r.name, r.group, ex,
                             crash, hang, fmt::format("{}/{}", stop_ok, stop_n), fmt::format("{}/{}", truth_ok, truth_n),
                             fmt::format("{}/{}", claim_ok, claim_n),
                             fmt::format("{}/{}", intact, n), fmt::format("{}/{}", res_ok, res_n), lost_r,
                             r.description);
    crashes += static_cast<size_t>(crash);
    hangs += static_cast<size_t>(hang);
    lost += static_cast<size_t>(lost_r);
    stops_missing += static_cast<size_t>(stop_n - stop_ok - by_drive);
    stops_by_drive += static_cast<size_t>(by_drive);
    truth_missing += static_cast<size_t>(truth_n - truth_ok);
    if (stop_n > stop_ok + by_drive)
      missing_rows += fmt::format("{}{} {}", missing_rows.empty() ? "" : ", ", stop_n - stop_ok - by_drive, r.name);
    dishonest += static_cast<size_t>(claim_n - claim_ok);
    broken += static_cast<size_t>(n - intact);
    resume_failed += static_cast<size_t>(res_n - res_ok);
  }
  return t;
}

void PrintTargets(const FaultTotals& t) {
  const auto& [crashes, hangs, lost, stops_missing, broken, resume_failed, dishonest, stops_by_drive, truth_missing, missing_rows] = t;
  auto met = [](size_t bad) { return bad == 0 ? "met" : "NOT MET"; };
  std::cout << "\ncolumns: stop wire = the drive's last statusword in can.log has the power stage off, of the runs where "
               "the process lived and the drive had been enabled; truth = the sim drive's own state at exit (power stage off, "
               "shaft still), not from the bus; claims = 'motor stopped' said only where the wire shows it; intact = every listed frame decodes, no temporaries, no unlisted files; resume = completed, of those "
               "that needed it\n"
            << fmt::format("targets: crashes 0 ({}: {}), hangs 0 ({}: {}), lost frames 0 ({}: {}), stop on the wire where the "
                           "process lives ({}: {} missing; {} more where the bus was down for good, stopped by the "
                           "drive's own supervision as the sim's truth shows, ngarig saying it could not confirm), the "
                           "drive stopped at exit by the sim's truth ({}: {} not), claims honest ({}: {} not), sessions "
                           "intact ({}: {} broken), resume completes ({}: {} failed)\n",
                           met(crashes), crashes, met(hangs), hangs, met(lost), lost, met(stops_missing), stops_missing,
                           stops_by_drive, met(truth_missing), truth_missing,
                           met(dishonest), dishonest, met(broken), broken, met(resume_failed), resume_failed);
  if (!missing_rows.empty()) std::cout << "stops not on the wire: " << missing_rows << "\n";
}

void WriteFaultsJson(const FaultArgs& a, const std::vector<CaseResult>& results, const FaultTotals& t) {
  if (a.json.empty()) return;
  json j;
  j["seeds"] = a.seeds;
  j["cases"] = json::array();
  for (const auto& c : results) j["cases"].push_back(CaseJson(c));
  j["totals"] = {{"crashes", t.crashes},         {"hangs", t.hangs},         {"lost_frames", t.lost},
                 {"stops_missing", t.stops_missing}, {"stops_by_drive_supervision", t.stops_by_drive},
                 {"truth_not_stopped", t.truth_missing}, {"claims_dishonest", t.dishonest}, {"sessions_broken", t.broken},
                 {"resumes_failed", t.resume_failed}};
  util::WriteFileAtomic(a.json, j.dump(2) + "\n");
}

int RunBenchFaults(const FaultArgs& a) {
  const std::vector<Row> rows = SelectRows(a);
  const fs::path work = a.out.empty() ? fs::temp_directory_path() / fmt::format("ngarig-bench-faults-{}", getpid())
                                      : fs::path(a.out);
  fs::create_directories(work);
  const std::vector<CaseResult> results = RunCases(rows, a, work);
  const FaultTotals t = PrintRowTable(rows, results, a);
  PrintTargets(t);
  WriteFaultsJson(a, results, t);
  if (a.out.empty()) fs::remove_all(work);
  return kExitOk;
}

}  // namespace

void RegisterBenchFaultsSubcommand(CLI::App& bench, CommandAction& action) {
  auto a = std::make_shared<FaultArgs>();
  auto* f = bench.add_subcommand("faults", "The fault matrix: every simulated drive, bus, camera, signal and write fault x "
                                           "seeds, each a real scan, judged on the wire, in the session and on resume");
  f->add_option("--seeds", a->seeds, "runs per row, each with its own random moment and parameters")
      ->check(CLI::Range(1, 1000))
      ->capture_default_str();
  f->add_option("--first-seed", a->first_seed, "the first seed")->capture_default_str();
  f->add_option("--rows", a->rows, "all, or a comma list of rows and groups (drive, bus, camera, signal, disk)")
      ->capture_default_str();
  f->add_option("--jobs", a->jobs, "scans at a time (they wait on the simulated rig's real time, not the CPU)")
      ->check(CLI::Range(1, 64))
      ->capture_default_str();
  f->add_option("--timeout-s", a->timeout_s, "a scan or resume running longer is a hang (killed)")
      ->check(CLI::Range(10.0, 3600.0))
      ->capture_default_str();
  f->add_option("--out", a->out, "keep every case's folder (session, logs, faults file) here");
  f->add_option("--json", a->json, "write every case's figures as JSON to this file");
  f->callback([&action, a] { action = [a] { return RunBenchFaults(*a); }; });
}

}  // namespace ngarig::app
