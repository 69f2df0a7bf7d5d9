// ngarig sim camera: the rendered rig as a camera of its own process, for the whole rig over kernel
// interfaces (issue #21): it writes frames into a V4L2 output device (v4l2loopback's /dev/videoN),
// rendered at the turntable angle the drive reports on the CAN bus (TPDO1: statusword, position actual
// value; the default mapping of `ngarig sim drive`). `ngarig scan --camera /dev/videoN` then reads them
// as it would a webcam's.
//
// A frame is written only while it shows the angle the drive reports now: when the reported position
// changes (the table moves), writing stops until the new angle has been rendered, which happens once
// the drive reports "target reached" (statusword bit 10) or the position has held for 200 ms. So every
// frame a scan takes after a move settled shows the table where it stands, as the in-process sim
// camera's do.
// The sensor noise is seeded by the angle (rig seed + round(angle in millidegrees)): the same angle
// gives the same frame.
#include <fcntl.h>
#include <fmt/format.h>
#include <linux/videodev2.h>
#include <spdlog/spdlog.h>
#include <sys/ioctl.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstring>
#include <mutex>
#include <optional>
#include <thread>

#include "command.h"
#include "stop_signals.h"
#include "ngarig/acquisition/errors.h"
#include "ngarig/app/cli.h"
#include "ngarig/firmware_iface/socketcan_bus.h"
#include "ngarig/sim/render_camera.h"
#include "ngarig/sim/rig.h"
#include "ngarig/sim/sim_drive.h"

namespace ngarig::app {
namespace {

struct SimCameraArgs {
  std::string device, can, rig;
  int node = 1;
  int64_t counts_per_rev = sim::SimDriveOptions{}.counts_per_rev;
  double fps = 25;
  int threads = -1;  // renderer threads; -1: the rig's
};

// A V4L2 output device (v4l2loopback) fed with write(): BGR24 frames of a fixed size.
class V4l2Output {
 public:
  V4l2Output(const std::string& path, int width, int height) : path_(path) {
    fd_ = ::open(path.c_str(), O_RDWR | O_CLOEXEC);
    if (fd_ < 0) Fail("open", errno);
    v4l2_capability cap{};
    if (::ioctl(fd_, VIDIOC_QUERYCAP, &cap) == -1) Fail("VIDIOC_QUERYCAP", errno);
    const uint32_t caps = (cap.capabilities & V4L2_CAP_DEVICE_CAPS) ? cap.device_caps : cap.capabilities;
    if (!(caps & V4L2_CAP_VIDEO_OUTPUT))
      throw acq::CameraError(fmt::format("{} ({}) is not a video output device (v4l2loopback is: modprobe "
                                         "v4l2loopback)",
                                         path, reinterpret_cast<const char*>(cap.card)),
                             "the feeder writes into a V4L2 output device");
    v4l2_format f{};
    f.type = V4L2_BUF_TYPE_VIDEO_OUTPUT;
    f.fmt.pix.width = static_cast<uint32_t>(width);
    f.fmt.pix.height = static_cast<uint32_t>(height);
    f.fmt.pix.pixelformat = V4L2_PIX_FMT_BGR24;
    f.fmt.pix.field = V4L2_FIELD_NONE;
    f.fmt.pix.bytesperline = static_cast<uint32_t>(width * 3);
    f.fmt.pix.sizeimage = static_cast<uint32_t>(width * height * 3);
    f.fmt.pix.colorspace = V4L2_COLORSPACE_SRGB;
    if (::ioctl(fd_, VIDIOC_S_FMT, &f) == -1) Fail("VIDIOC_S_FMT (BGR24 output)", errno);
    if (f.fmt.pix.width != static_cast<uint32_t>(width) || f.fmt.pix.height != static_cast<uint32_t>(height) ||
        f.fmt.pix.pixelformat != V4L2_PIX_FMT_BGR24)
      throw acq::CameraError(fmt::format("{} did not take BGR24 {}x{} (it set {}x{})", path, width, height,
                                         f.fmt.pix.width, f.fmt.pix.height),
                             "check the device with v4l2-ctl --all");
  }
  ~V4l2Output() {
    if (fd_ >= 0) ::close(fd_);
  }
  V4l2Output(const V4l2Output&) = delete;
  V4l2Output& operator=(const V4l2Output&) = delete;

  void Write(const cv::Mat& bgr) {
    const cv::Mat m = bgr.isContinuous() ? bgr : bgr.clone();
    const auto* p = m.ptr<uint8_t>();
    std::size_t left = m.total() * m.elemSize();
    while (left > 0) {
      const ssize_t n = ::write(fd_, p, left);
      if (n < 0) {
        if (errno == EINTR) continue;
        Fail("write", errno);
      }
      p += n;
      left -= static_cast<std::size_t>(n);
    }
  }

 private:
  [[noreturn]] void Fail(const char* what, int e) const {
    throw acq::CameraError(fmt::format("sim camera: {} on {} failed: {}", what, path_, std::strerror(e)),
                           "is v4l2loopback loaded (modprobe v4l2loopback) and is this its device?", e);
  }
  std::string path_;
  int fd_ = -1;
};

// The drive's reported angle, from its TPDO1 (statusword u16, position actual value i32), read by a listener
// thread that is joined on every way out.
class ReportedAngle {
 public:
  ReportedAngle(fw::SocketCanBus& bus, uint32_t tpdo1, double deg_per_count)
      : bus_(bus), tpdo1_(tpdo1), deg_per_count_(deg_per_count), listener_([this] { Listen(); }) {}
  ~ReportedAngle() {
    done_ = true;
    listener_.join();
  }
  ReportedAngle(const ReportedAngle&) = delete;
  ReportedAngle& operator=(const ReportedAngle&) = delete;

  double Now() const {
    std::lock_guard lock(m_);
    return reported_deg_.value_or(0.0);
  }
  // The angle to show, once it holds (nullopt while the table moves).
  std::optional<double> Settled() const {
    std::lock_guard lock(m_);
    if (!reported_deg_) return 0.0;  // before the drive's first TPDO: the table at zero
    if (target_reached_ || std::chrono::steady_clock::now() - changed_at_ > std::chrono::milliseconds(200))
      return reported_deg_;
    return std::nullopt;
  }

 private:
  void Listen() {
    while (!done_) {
      auto f = bus_.Receive(std::chrono::milliseconds(50));
      if (!f || f->id != tpdo1_ || f->dlc < 6) continue;
      const int32_t counts = static_cast<int32_t>(static_cast<uint32_t>(f->data[2]) | (static_cast<uint32_t>(f->data[3]) << 8) |
                                                  (static_cast<uint32_t>(f->data[4]) << 16) |
                                                  (static_cast<uint32_t>(f->data[5]) << 24));
      const uint16_t statusword = static_cast<uint16_t>(f->data[0] | (f->data[1] << 8));
      std::lock_guard lock(m_);
      const double deg = counts * deg_per_count_;
      if (!reported_deg_ || *reported_deg_ != deg) changed_at_ = std::chrono::steady_clock::now();
      reported_deg_ = deg;
      target_reached_ = (statusword & 0x0400) != 0;
    }
  }
  fw::SocketCanBus& bus_;
  const uint32_t tpdo1_;
  const double deg_per_count_;
  mutable std::mutex m_;
  std::optional<double> reported_deg_;
  bool target_reached_ = true;
  std::chrono::steady_clock::time_point changed_at_ = std::chrono::steady_clock::now();
  std::atomic<bool> done_{false};
  std::thread listener_;  // last: started once every member it reads exists
};

struct SimCameraCounts {
  int64_t renders = 0, written = 0;
};

// Writes frames at `fps` until a signal: each shows the table at the drive's settled angle, rendered again
// when that changes; nothing is written while the table moves.
SimCameraCounts StreamFrames(const std::shared_ptr<const sim::Scene>& scene, uint64_t seed, const ReportedAngle& angle,
                             V4l2Output& out, double fps, const StopSignals& signals) {
  const auto period = std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::duration<double>(1.0 / fps));
  std::optional<double> shown_deg;
  cv::Mat frame;
  SimCameraCounts n;
  auto next = std::chrono::steady_clock::now();
  while (signals.received() == 0) {
    const double now_deg = angle.Now();
    if (!shown_deg || std::abs(*shown_deg - now_deg) > 1e-9) {
      // Moving: no frame shows the table where it is.
      if (!angle.Settled()) {
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
        continue;
      }
      // The table is elsewhere than the frame shows: render it there (nothing is written meanwhile).
      sim::SimCameraOptions co;
      co.seed = seed + static_cast<uint64_t>(std::llround(std::abs(now_deg) * 1000.0));
      co.motion_subframes = 1;
      sim::SimCamera cam(scene, sim::SimCamera::Constant([now_deg] { return now_deg; }), co);
      frame = cam.Capture();
      shown_deg = now_deg;
      ++n.renders;
      if (std::abs(angle.Now() - now_deg) > 1e-9) continue;  // it moved on while rendering
      next = std::chrono::steady_clock::now();
    }
    out.Write(frame);
    ++n.written;
    next += period;
    std::this_thread::sleep_until(next);
  }
  return n;
}

int RunSimCamera(const SimCameraArgs& a) {
  sim::RigConfig rig;
  if (!a.rig.empty()) rig = sim::LoadRig(a.rig);
  if (a.threads >= 0) rig.quality.threads = a.threads;
  rig.Check();
  auto scene = std::make_shared<const sim::Scene>(rig);
  fw::SocketCanOptions so;
  so.interface = a.can;
  fw::SocketCanBus bus(so);  // CanInitError (exit 3) when the kernel or the interface lacks CAN
  const uint32_t tpdo1 = 0x180 + static_cast<uint32_t>(a.node);
  bus.SetFilters({fw::CanFilter{tpdo1, 0x7FF, false}});
  V4l2Output out(a.device, rig.camera.width_px, rig.camera.height_px);
  StopSignals signals;
  const ReportedAngle angle(bus, tpdo1, 360.0 / static_cast<double>(a.counts_per_rev));
  spdlog::info("sim camera: {}x{} BGR24 into {} at {:.0f} fps, the angle from node {}'s TPDO1 on {}; SIGINT/SIGTERM "
               "stops it",
               rig.camera.width_px, rig.camera.height_px, a.device, a.fps, a.node, bus.Name());
  const SimCameraCounts n = StreamFrames(scene, rig.seed, angle, out, a.fps, signals);
  spdlog::info("sim camera: stopped by signal {} ({} renders, {} frames written)", signals.received(), n.renders,
               n.written);
  return kExitOk;
}

}  // namespace

void RegisterSimCameraSubcommand(CLI::App& sim, CommandAction& action) {
  auto args = std::make_shared<SimCameraArgs>();
  auto* cmd = sim.add_subcommand(
      "camera",
      "Feed the rendered rig into a V4L2 output device (v4l2loopback) at the angle the drive reports on CAN, until "
      "SIGINT/SIGTERM (docs/vcan.md)");
  cmd->add_option("--device", args->device, "V4L2 output device (v4l2loopback), e.g. /dev/video8")->required();
  cmd->add_option("--can", args->can, "CAN interface the drive is on (e.g. vcan0)")->required();
  cmd->add_option("--node", args->node, "the drive's CANopen node id")->check(CLI::Range(1, 127))->capture_default_str();
  cmd->add_option("--counts-per-rev", args->counts_per_rev, "the drive's position counts per turntable revolution")
      ->check(CLI::Range(int64_t{1}, int64_t{1} << 30))
      ->capture_default_str();
  cmd->add_option("--sim-rig", args->rig, "the simulated rig file (docs/sim-rig.md); default: the default rig")
      ->check(CLI::ExistingFile);
  cmd->add_option("--fps", args->fps, "frames per second written while the angle holds")
      ->check(CLI::Range(1.0, 120.0))
      ->capture_default_str();
  cmd->add_option("--threads", args->threads, "renderer threads (0: all cores); default: the rig's")
      ->check(CLI::Range(0, 256));
  cmd->callback([&action, args] { action = [args] { return RunSimCamera(*args); }; });
}

}  // namespace ngarig::app
