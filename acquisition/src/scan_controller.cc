#include "ngarig/acquisition/scan_controller.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <csignal>
#include <ctime>
#include <condition_variable>
#include <deque>
#include <mutex>
#include <opencv2/imgcodecs.hpp>
#include <thread>

#include "ngarig/acquisition/errors.h"
#include "ngarig/acquisition/frame_checks.h"
#include "ngarig/firmware_iface/error.h"
#include "ngarig/util/image_read.h"
#include "ngarig/util/utc_now.h"
#include "ngarig/util/units.h"

namespace ngarig::acq {

namespace fs = std::filesystem;
using std::chrono::nanoseconds;

namespace {


std::string SystemUtcNow() { return util::UtcNowIso8601(); }

const char* HintForCheck(const std::string& check) {
  if (check == "black") return "check the lighting, the lens cap and the exposure (raise exposure or gain)";
  if (check == "saturated") return "lower the exposure or gain, or the light";
  if (check == "frozen")
    return "the camera delivered a stale frame: check its USB connection, or raise flush_frames";
  if (check == "blurred")
    return "the rig may still be vibrating (raise extra_settle_ms) or the focus moved; blur_ratio_min sets the limit";
  return "the camera changed its resolution or format: check the camera settings";
}

std::vector<ViewRecord>& ListOf(Session& s, Pass p) { return p == Pass::kBackground ? s.background : s.views; }

// The image of the good view of `pass` with the highest index, if any.
const ViewRecord* LastGood(const Session& s, Pass pass) {
  const auto& list = pass == Pass::kBackground ? s.background : s.views;
  const ViewRecord* best = nullptr;
  for (const auto& v : list)
    if (v.status == ViewStatus::kOk && (!best || v.index > best->index)) best = &v;
  return best;
}

}  // namespace

// Persists views in order, on its own thread (overlap_writes) or at once. Each job writes the frame, its
// sidecar and then session.json (serialized when the job was made, so it lists only views submitted up
// to it). After the first failure every later job is dropped; Failed() lists the views not on disk.
class ViewWriter {
 public:
  struct Job {
    Pass pass;
    int index;
    cv::Mat image;
    fs::path image_path, meta_path, session_path;
    std::string meta_text, session_text;
  };

  ViewWriter(FileSystem& fs, const fw::Clock& clock, bool threaded) : fs_(fs), clock_(clock) {
    if (threaded) thread_ = std::thread([this] { Loop(); });
  }
  ~ViewWriter() {
    {
      std::lock_guard lk(mu_);
      stop_ = true;
    }
    cv_.notify_all();
    if (thread_.joinable()) thread_.join();
  }

  void Submit(Job job) {
    if (!thread_.joinable()) {
      Write(job);
      return;
    }
    std::unique_lock lk(mu_);
    space_.wait(lk, [&] { return queue_.size() < 2 || stop_; });  // at most two views in memory
    queue_.push_back(std::move(job));
    cv_.notify_all();
  }
  // Waits until every submitted job is written (or dropped).
  void Drain() {
    std::unique_lock lk(mu_);
    idle_.wait(lk, [&] { return queue_.empty() && !busy_; });
  }
  void ThrowIfFailed() {
    std::lock_guard lk(mu_);
    if (error_) std::rethrow_exception(error_);
  }
  std::vector<std::pair<Pass, int>> Failed() {
    std::lock_guard lk(mu_);
    return failed_;
  }
  std::chrono::nanoseconds busy_time() const { return std::chrono::nanoseconds(busy_ns_.load()); }

 private:
  void Write(const Job& job) {
    {
      std::lock_guard lk(mu_);
      if (error_) {
        failed_.emplace_back(job.pass, job.index);
        return;
      }
    }
    const auto t0 = clock_.Now();
    try {
      std::vector<uint8_t> png;
      if (!cv::imencode(".png", job.image, png, {cv::IMWRITE_PNG_COMPRESSION, 3}))
        throw StorageError(fmt::format("encoding view {} as PNG failed", job.index), "report this as a bug");
      fs_.WriteFileAtomic(job.image_path, std::span<const uint8_t>(png));
      fs_.WriteFileAtomic(job.meta_path, job.meta_text);
      fs_.WriteFileAtomic(job.session_path, job.session_text);
    } catch (...) {
      std::lock_guard lk(mu_);
      error_ = std::current_exception();
      failed_.emplace_back(job.pass, job.index);
    }
    busy_ns_ += (clock_.Now() - t0).count();
  }
  void Loop() {
    std::unique_lock lk(mu_);
    for (;;) {
      cv_.wait(lk, [&] { return stop_ || !queue_.empty(); });
      if (queue_.empty()) {
        if (stop_) return;
        continue;
      }
      Job job = std::move(queue_.front());
      queue_.pop_front();
      busy_ = true;
      space_.notify_all();
      lk.unlock();
      Write(job);
      lk.lock();
      busy_ = false;
      if (queue_.empty()) idle_.notify_all();
    }
  }

  FileSystem& fs_;
  const fw::Clock& clock_;
  std::mutex mu_;
  std::condition_variable cv_, space_, idle_;
  std::deque<Job> queue_;
  bool busy_ = false;
  bool stop_ = false;
  std::exception_ptr error_;
  std::vector<std::pair<Pass, int>> failed_;
  std::atomic<int64_t> busy_ns_{0};
  std::thread thread_;
};

ScanController::ScanController(ScanOptions options, RigDescription rig, RotaryStage& stage, Camera& camera,
                               ScanEnvironment env, ScanHooks hooks)
    : options_(std::move(options)),
      rig_(std::move(rig)),
      stage_(stage),
      camera_(camera),
      env_(std::move(env)),
      hooks_(std::move(hooks)),
      fs_(env_.fs ? env_.fs : &DefaultFileSystem()) {
  if (!env_.clock) throw InputError("scan: ScanEnvironment.clock is required");
  if (!env_.sleep) throw InputError("scan: ScanEnvironment.sleep is required");
}

std::string ScanController::UtcNow() const { return hooks_.utc_now ? hooks_.utc_now() : SystemUtcNow(); }

void ScanController::CheckCancel() const {
  if (hooks_.check_storage) hooks_.check_storage();
  if (!hooks_.cancel_requested) return;
  if (auto reason = hooks_.cancel_requested()) throw ScanCancelled(*reason);
}

void ScanController::SleepFor(nanoseconds d) const {
  const nanoseconds slice = util::FromMs(options_.poll_interval_ms);
  while (d > nanoseconds{0}) {
    CheckCancel();
    const nanoseconds step = std::min(d, slice);
    env_.sleep(step);
    d -= step;
  }
}

void ScanController::Persist(const Session& session) { SaveSession(session, options_.out_dir, *fs_); }

// Devices before anything moves: the camera first (it moves nothing), then the drive; a failure stops the
// drive and closes the camera before it is rethrown.
void ScanController::OpenDevices() {
  try {
    camera_.Open();
    stage_.Connect();
  } catch (...) {
    stage_.Stop();
    if (camera_.IsOpen()) camera_.Close();
    throw;
  }
}

void ScanController::MoveAndSettle(double target_rel_deg, const std::string& what, ScanResult* result,
                                   nanoseconds* t_reached, nanoseconds* t_settled) {
  const fw::Clock& clock = *env_.clock;
  CheckCancel();
  const nanoseconds t0 = clock.Now();
  stage_.MoveToDeg(zero_deg_ + target_rel_deg);
  const nanoseconds deadline = t0 + nanoseconds(static_cast<int64_t>(options_.move_timeout_s * 1e9));
  const nanoseconds slice = util::FromMs(options_.poll_interval_ms);
  for (;;) {
    CheckCancel();
    const nanoseconds now = clock.Now();
    if (now >= deadline) {
      double at = std::nan("");
      try {
        at = stage_.PositionDeg() - zero_deg_;
      } catch (const std::exception&) {
      }
      throw fw::CanTimeoutError(
          fmt::format("{}: the turntable did not reach {:.3f} deg within {} s (it reports {:.3f} deg)", what,
                      target_rel_deg, options_.move_timeout_s, at),
          "check the drive for a blockage or a fault; raise move_timeout_s for a slow drive");
    }
    // The stage may block for the whole remaining time (fw::Turntable does; it watches SIGINT itself).
    if (stage_.WaitSettled(deadline - now)) break;
    if (clock.Now() == now) env_.sleep(slice);  // a stage that returned early without time passing
  }
  const nanoseconds reached = clock.Now();
  SleepFor(util::FromMs(options_.extra_settle_ms));
  const nanoseconds settled = clock.Now();
  if (result) {
    result->move_time += reached - t0;
    result->settle_time += settled - reached;
  }
  if (t_reached) *t_reached = reached;
  if (t_settled) *t_settled = settled;
}

void ScanController::CaptureView(Session& session, Pass pass, int k, FrameChecker& checker, ScanResult& result,
                                 ViewWriter& writer) {
  const fw::Clock& clock = *env_.clock;
  writer.ThrowIfFailed();  // the previous view's write
  const double commanded = k * options_.step_deg;
  const std::string what = fmt::format("view {} ({} pass)", k, PassName(pass));
  CheckCancel();
  camera_.BeginView(ViewContext{pass, k, commanded});
  const nanoseconds t_move = clock.Now();
  nanoseconds t_reached{0}, t_settled{0};
  MoveAndSettle(commanded, what, &result, &t_reached, &t_settled);

  const nanoseconds c0 = clock.Now();
  Frame frame;
  FrameStats stats;
  std::optional<FrameProblem> problem;
  int attempts = 0;
  for (int attempt = 0; attempt <= options_.capture_retries; ++attempt) {
    CheckCancel();
    camera_.Flush(t_settled, options_.flush_frames);
    frame = camera_.Capture();
    ++attempts;
    stats = MeasureFrame(frame.image, options_.checks.saturated_level);
    problem = checker.Check(frame.image, stats);
    if (!problem) break;
    spdlog::warn("{}: attempt {} of {}: the {} check failed: {}", what, attempts, options_.capture_retries + 1,
                 problem->check, problem->detail);
  }
  if (problem)
    throw FrameCheckError(fmt::format("{}: the {} check failed on all {} attempts: {}", what, problem->check, attempts,
                                      problem->detail),
                          HintForCheck(problem->check), problem->check, k);
  const double reported = stage_.PositionDeg() - zero_deg_;
  if (!(std::abs(reported - commanded) <= options_.position_tolerance_deg))
    throw fw::HardwareError(fmt::format("{}: the turntable reports {:.3f} deg after reaching the target {:.3f} deg "
                                        "(tolerance {} deg)",
                                        what, reported, commanded, options_.position_tolerance_deg),
                            "check the drive's position window and the mechanics (slip, backlash)");
  const nanoseconds c1 = clock.Now();
  result.capture_time += c1 - c0;

  ViewRecord v;
  v.pass = pass;
  v.index = k;
  v.status = ViewStatus::kOk;
  v.file = ViewFileName(pass, k);
  v.meta_file = ViewMetaFileName(pass, k);
  v.commanded_deg = commanded;
  v.reported_deg = reported;
  v.width_px = frame.image.cols;
  v.height_px = frame.image.rows;
  v.t_move_ns = t_move.count();
  v.t_reached_ns = t_reached.count();
  v.t_settled_ns = t_settled.count();
  v.t_capture_ns = frame.timestamp.count();
  v.captured_utc = UtcNow();
  v.run = run_;
  v.attempts = attempts;
  v.sharpness = stats.sharpness;

  session.rig.last_drive_deg = reported + zero_deg_;
  auto& list = ListOf(session, pass);
  list.erase(std::remove_if(list.begin(), list.end(), [k](const ViewRecord& r) { return r.index == k; }), list.end());
  list.push_back(v);
  std::sort(list.begin(), list.end(), [](const ViewRecord& a, const ViewRecord& b) { return a.index < b.index; });
  ViewWriter::Job job;
  job.pass = pass;
  job.index = k;
  job.image = frame.image.clone();  // a camera may reuse its buffer
  job.image_path = options_.out_dir / v.file;
  job.meta_path = options_.out_dir / v.meta_file;
  job.session_path = options_.out_dir / kSessionFileName;
  job.meta_text = SerializeFrameMetadata(v, frame.settings);
  job.session_text = SerializeSession(session);
  writer.Submit(std::move(job));
  result.persist_time = writer.busy_time();
  checker.Accept(frame.image, stats.sharpness);
  ++result.views_captured;
  spdlog::debug("{}: commanded {:.3f} deg, reported {:.3f} deg, {} attempt(s)", what, commanded, reported, attempts);
  if (hooks_.on_view) {
    ScanProgress p;
    p.pass = pass;
    p.index = k;
    p.steps = options_.steps;
    p.commanded_deg = commanded;
    p.reported_deg = reported;
    p.attempts = attempts;
    p.view_time = clock.Now() - t_move;
    p.elapsed = clock.Now() - started_;
    hooks_.on_view(p);
  }
}

ScanResult ScanController::Execute(Session session, bool resumed,
                                   const std::function<void(Session&, ScanResult&)>& prepare) {
  ScanResult result;
  result.session_dir = options_.out_dir;
  result.resumed = resumed;
  started_ = env_.clock->Now();
  std::unique_ptr<ViewWriter> writer;
  try {
    prepare(session, result);
    writer = std::make_unique<ViewWriter>(*fs_, *env_.clock, options_.overlap_writes);
    const cv::Size expected(session.camera.width_px, session.camera.height_px);
    FrameChecker checker(options_.checks, expected);
    // The frozen check compares with the previous accepted frame: on resume, the last good one on disk.
    const ViewRecord* prev = LastGood(session, Pass::kObject);
    if (!prev) prev = LastGood(session, Pass::kBackground);
    if (prev) {
      const cv::Mat img = util::ReadImage((options_.out_dir / prev->file).string(), cv::IMREAD_COLOR);
      if (!img.empty()) checker.SeedPrevious(img);
    }
    std::vector<Pass> passes;
    if (options_.background_pass) passes.push_back(Pass::kBackground);
    passes.push_back(Pass::kObject);
    for (Pass pass : passes) {
      checker.NewPass();
      for (const auto& v : ListOf(session, pass))
        if (v.status == ViewStatus::kOk && v.sharpness) checker.SeedSharpness(*v.sharpness);
      if (pass == Pass::kObject && options_.background_pass && session.GoodViews(Pass::kObject) == 0) {
        if (options_.return_to_zero) MoveAndSettle(0, "return to 0 after the background pass", &result, nullptr, nullptr);
        writer->Drain();  // the background pass is on disk before anyone is asked to touch the rig
        writer->ThrowIfFailed();
        if (hooks_.between_passes)
          hooks_.between_passes(options_.out_dir);
        else
          spdlog::info("background pass done; continuing with the object pass");
        CheckCancel();
      }
      for (int k = 0; k < options_.steps; ++k) {
        const ViewRecord* done = session.Find(pass, k);
        if (done && done->status == ViewStatus::kOk) {
          ++result.views_skipped;
          continue;
        }
        CaptureView(session, pass, k, checker, result, *writer);
      }
    }
    if (options_.return_to_zero) MoveAndSettle(0, "return to 0", &result, nullptr, nullptr);
    writer->Drain();
    writer->ThrowIfFailed();
    result.persist_time = writer->busy_time();
    writer.reset();
    session.rig.last_drive_deg = stage_.PositionDeg();
    if (hooks_.check_storage) hooks_.check_storage();  // the CAN log whole up to here too
    session.status = SessionStatus::kComplete;
    session.incomplete_reason.clear();
    Persist(session);
  } catch (const std::exception& e) {
    stage_.Stop();
    if (writer) {
      // Finish the views already captured; the ones that could not be written are not in the session.
      writer->Drain();
      for (const auto& [pass, index] : writer->Failed()) {
        auto& list = ListOf(session, pass);
        list.erase(std::remove_if(list.begin(), list.end(), [i = index](const ViewRecord& r) { return r.index == i; }),
                   list.end());
      }
      writer.reset();
    }
    try {
      if (stage_.PositionLost()) {
        session.rig.position_lost = true;  // what the drive reports now is not to be trusted
      } else {
        session.rig.last_drive_deg = stage_.PositionDeg();
      }
    } catch (const std::exception&) {
    }
    // A stop the user asked for is a cancellation whatever the stage made of it (fw::InterruptedError).
    std::optional<std::string> cancelled;
    if (hooks_.cancel_requested && !dynamic_cast<const ScanCancelled*>(&e)) cancelled = hooks_.cancel_requested();
    std::string reason = cancelled ? *cancelled + " (" + e.what() + ")" : std::string(e.what());
    if (const auto* hw = dynamic_cast<const fw::HardwareError*>(&e); hw && !hw->hint().empty())
      reason += " — " + hw->hint();
    else if (const auto* st = dynamic_cast<const StorageError*>(&e); st && !st->hint().empty())
      reason += " — " + st->hint();
    session.status = SessionStatus::kIncomplete;
    session.incomplete_reason = reason;
    try {
      Persist(session);
    } catch (const std::exception& e2) {
      spdlog::error("could not mark session {} incomplete ({}); its session.json is the last good state",
                    options_.out_dir.string(), e2.what());
    }
    try {
      camera_.Close();
    } catch (const std::exception&) {
    }
    if (cancelled) throw ScanCancelled(reason);
    throw;
  }
  camera_.Close();
  result.elapsed = env_.clock->Now() - started_;
  return result;
}

ScanResult ScanController::Run() {
  options_.Check();
  const fs::path& dir = options_.out_dir;
  std::error_code ec;
  // The folder must be new or empty (a can.log the caller opened already for this scan, and logs
  // of earlier failed starts, are fine).
  if (!IsUnstartedSessionFolder(dir))
    throw InputError(fmt::format("session folder {} exists and is not empty: choose a new --out, or continue that "
                                 "session with --resume {}",
                                 dir.string(), dir.string()));
  OpenDevices();
  Session s;
  s.producer = env_.producer;
  s.created_utc = UtcNow();
  s.status = SessionStatus::kInProgress;
  s.runs = 1;
  run_ = 0;
  s.rig.kind = rig_.kind;
  s.rig.can_iface = rig_.can_iface;
  s.rig.drive = rig_.drive.empty() ? stage_.Describe() : rig_.drive;
  s.rig.steps = options_.steps;
  s.rig.step_deg = options_.step_deg;
  s.rig.extra_settle_ms = options_.extra_settle_ms;
  s.rig.flush_frames = options_.flush_frames;
  s.rig.capture_retries = options_.capture_retries;
  s.rig.background_pass = options_.background_pass;
  s.rig.homing = HomingName(options_.homing);
  s.camera = camera_.Settings();
  s.can_log = rig_.kind == "recorded" ? "" : "can.log";
  try {
    fs_->CreateDirectories(dir / "frames");
    if (options_.background_pass) fs_->CreateDirectories(dir / "background");
    Persist(s);
  } catch (...) {
    stage_.Stop();
    camera_.Close();
    throw;
  }
  return Execute(std::move(s), false, [this](Session& session, ScanResult& result) {
    if (options_.homing == Homing::kHome) {
      spdlog::info("homing the turntable");
      const auto h0 = env_.clock->Now();
      stage_.Home();
      result.home_time = env_.clock->Now() - h0;
      result.homed = true;
      zero_deg_ = 0;
    } else {
      zero_deg_ = stage_.PositionDeg();
    }
    session.rig.zero_offset_deg = zero_deg_;
    Persist(session);
  });
}

ScanResult ScanController::Resume() {
  if (options_.out_dir.empty()) throw InputError("scan options: out_dir (the session to resume) is required");
  Session s = LoadSession(options_.out_dir);
  if (s.status == SessionStatus::kComplete)
    throw InputError(fmt::format("session {} is complete: nothing to resume", options_.out_dir.string()));
  if (s.rig.kind == "external")
    throw InputError(fmt::format("session {} was written by another tool; only ngarig scans can be resumed",
                                 options_.out_dir.string()));
  // The geometry is the session's.
  options_.steps = s.rig.steps;
  options_.step_deg = s.rig.step_deg;
  options_.background_pass = s.rig.background_pass;
  options_.homing = ParseHoming(s.rig.homing);
  options_.Check();
  OpenDevices();
  const CameraSettings cam = camera_.Settings();
  if (cam.width_px != s.camera.width_px || cam.height_px != s.camera.height_px) {
    camera_.Close();
    throw InputError(fmt::format("the camera gives {}x{} px but session {} was captured at {}x{}: resume with the "
                                 "same camera settings",
                                 cam.width_px, cam.height_px, options_.out_dir.string(), s.camera.width_px,
                                 s.camera.height_px));
  }
  RemoveStaleTemporaries(options_.out_dir);
  RemoveStaleTemporaries(options_.out_dir / "frames");
  RemoveStaleTemporaries(options_.out_dir / "background");
  s.runs += 1;
  run_ = s.runs - 1;
  s.status = SessionStatus::kInProgress;
  s.incomplete_reason.clear();
  spdlog::info("resuming {}: {} of {} object views{} already good", options_.out_dir.string(),
               s.GoodViews(Pass::kObject), s.rig.steps,
               s.rig.background_pass ? fmt::format(", {} of {} background views", s.GoodViews(Pass::kBackground), s.rig.steps)
                                     : std::string());
  return Execute(std::move(s), true, [this](Session& session, ScanResult& result) {
    fs_->CreateDirectories(options_.out_dir / "frames");
    if (options_.background_pass) fs_->CreateDirectories(options_.out_dir / "background");
    Persist(session);
    const double here = stage_.PositionDeg();
    const bool moved = session.rig.last_drive_deg &&
                       !(std::abs(here - *session.rig.last_drive_deg) <= options_.position_tolerance_deg);
    if (moved)
      spdlog::warn("the drive reports {:.3f} deg but the scan left it at {:.3f} deg: its position is lost", here,
                   *session.rig.last_drive_deg);
    if (session.rig.position_lost) spdlog::warn("the drive lost its position during the last run");
    if (stage_.PositionLost() || moved || session.rig.position_lost) {
      if (options_.homing != Homing::kHome)
        throw fw::HardwareError(
            "the drive lost its position (rebooted?) and this session's zero was the position at its start "
            "(homing: current), which cannot be found again",
            "start a new scan; use homing: home to make scans resumable after a drive reboot");
      spdlog::info("the drive lost its position: homing again");
      const auto h0 = env_.clock->Now();
      stage_.Home();
      result.home_time = env_.clock->Now() - h0;
      result.homed = true;
      zero_deg_ = 0;
      session.rig.zero_offset_deg = 0;
      session.rig.position_lost = false;
      Persist(session);
    } else {
      zero_deg_ = session.rig.zero_offset_deg;
    }
  });
}

// ---------------------------------------------------------------------------------------------------------

namespace {
volatile std::sig_atomic_t g_signal = 0;
std::atomic<int> g_instances{0};
struct sigaction g_old_int {}, g_old_term {};
extern "C" void OnSignal(int sig) { g_signal = sig; }
}  // namespace

SignalCancellation::SignalCancellation() {
  if (g_instances.fetch_add(1) != 0) {
    g_instances.fetch_sub(1);
    throw std::logic_error("SignalCancellation: only one may be active at a time");
  }
  g_signal = 0;
  struct sigaction sa {};
  sa.sa_handler = OnSignal;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = 0;  // no SA_RESTART: blocking calls return EINTR and the scan notices soon
  sigaction(SIGINT, &sa, &g_old_int);
  sigaction(SIGTERM, &sa, &g_old_term);
}

SignalCancellation::~SignalCancellation() {
  sigaction(SIGINT, &g_old_int, nullptr);
  sigaction(SIGTERM, &g_old_term, nullptr);
  g_instances.fetch_sub(1);
}

int SignalCancellation::signal() const { return g_signal; }

std::optional<std::string> SignalCancellation::Poll() const {
  const int s = g_signal;
  if (s == SIGINT) return std::string("interrupted by SIGINT");
  if (s == SIGTERM) return std::string("terminated by SIGTERM");
  if (s != 0) return fmt::format("stopped by signal {}", s);
  return std::nullopt;
}

int ExitCodeFor(const std::exception& e) {
  if (dynamic_cast<const std::invalid_argument*>(&e)) return 2;
  if (dynamic_cast<const fw::HardwareError*>(&e)) return 3;
  return 1;
}

}  // namespace ngarig::acq
