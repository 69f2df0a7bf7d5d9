#include "ngarig/acquisition/v4l2_camera.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "ngarig/acquisition/errors.h"

namespace ngarig::acq {

namespace {
constexpr const char* kListHint =
    "check which cameras exist with `v4l2-ctl --list-devices` (package v4l-utils), that the camera is plugged "
    "in, and that this user may open it (group 'video')";

std::string FourccText(double v) {
  const auto c = static_cast<uint32_t>(v);
  std::string s;
  for (int i = 0; i < 4; ++i) {
    const char ch = static_cast<char>((c >> (8 * i)) & 0xFF);
    s += (ch >= 32 && ch < 127) ? ch : '?';
  }
  return s;
}
}  // namespace

void V4l2CameraOptions::Check() const {
  auto bad = [](const std::string& what) { throw InputError("V4L2 camera options: " + what); };
  if (device.empty()) bad("device must name a device path (/dev/video0) or an index (0)");
  if (width_px < 16 || width_px > 8192) bad(fmt::format("width_px must be in 16..8192, got {}", width_px));
  if (height_px < 16 || height_px > 8192) bad(fmt::format("height_px must be in 16..8192, got {}", height_px));
  if (fourcc != "MJPG" && fourcc != "YUYV") bad("fourcc must be MJPG or YUYV, got '" + fourcc + "'");
  if (exposure && !(*exposure > 0 && *exposure <= 1e6)) bad(fmt::format("exposure must be in (0, 1e6], got {}", *exposure));
  if (gain && !(*gain >= 0 && *gain <= 1e4)) bad(fmt::format("gain must be in 0..1e4, got {}", *gain));
  if (white_balance_k && !(*white_balance_k >= 2000 && *white_balance_k <= 10000))
    bad(fmt::format("white_balance_k must be in 2000..10000 K, got {}", *white_balance_k));
  if (buffer_size < 1 || buffer_size > 32) bad(fmt::format("buffer_size must be in 1..32, got {}", buffer_size));
}

std::optional<int> V4l2CameraOptions::Index() const {
  if (device.empty() || device.size() > 2) return std::nullopt;
  for (char c : device)
    if (c < '0' || c > '9') return std::nullopt;
  const int i = std::stoi(device);
  return i <= 63 ? std::optional<int>(i) : std::nullopt;
}

struct V4l2Camera::Impl {
  cv::VideoCapture cap;
  bool fresh_grabbed = false;  // Flush grabbed a frame new enough: Capture retrieves it
};

V4l2Camera::V4l2Camera(V4l2CameraOptions options, const fw::Clock& clock)
    : options_(std::move(options)), clock_(clock), impl_(std::make_unique<Impl>()) {}

V4l2Camera::~V4l2Camera() { Close(); }

bool V4l2Camera::IsOpen() const { return impl_->cap.isOpened(); }

void V4l2Camera::Open() {
  if (impl_->cap.isOpened()) return;  // already open (the CLI opens it first to fail early)
  options_.Check();
  const std::string& dev = options_.device;
  const std::optional<int> index = options_.Index();
  const std::string path = index ? "/dev/video" + std::to_string(*index) : dev;
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) {
    const int e = errno;
    throw CameraError(fmt::format("camera {} not found ({})", path, std::strerror(e)), kListHint, e);
  }
  if (!S_ISCHR(st.st_mode))
    throw CameraError(fmt::format("camera {} is not a video device (not a character device)", path), kListHint);
  if (::access(path.c_str(), R_OK | W_OK) != 0) {
    const int e = errno;
    throw CameraError(fmt::format("no permission to open camera {} ({})", path, std::strerror(e)),
                      "add this user to group 'video' (sudo usermod -aG video $USER, then log in again)", e);
  }
  cv::VideoCapture& cap = impl_->cap;
  const bool opened = index ? cap.open(*index, cv::CAP_V4L2) : cap.open(path, cv::CAP_V4L2);
  if (!opened || !cap.isOpened())
    throw CameraError(fmt::format("could not open camera {} with V4L2", path),
                      std::string("is another program using it? ") + kListHint);

  CameraSettings s;
  s.backend = "v4l2";
  s.device = path;
  auto warn = [&](const std::string& msg) {
    spdlog::warn("camera {}: {}", path, msg);
    s.warnings.push_back(msg);
  };
  // Sets a property and reads it back; returns the value the device reports.
  auto set = [&](int prop, const char* name, double want, double tol) -> std::optional<double> {
    const bool ok = cap.set(prop, want);
    const double got = cap.get(prop);
    if (!ok || !(std::abs(got - want) <= tol)) {
      warn(fmt::format("{} did not stick: asked {}, the device reports {}{}", name, want, got,
                       ok ? "" : " (the driver refused it)"));
      return std::nullopt;
    }
    return got;
  };

  const double want_fourcc = cv::VideoWriter::fourcc(options_.fourcc[0], options_.fourcc[1], options_.fourcc[2],
                                                     options_.fourcc[3]);
  cap.set(cv::CAP_PROP_FOURCC, want_fourcc);
  cap.set(cv::CAP_PROP_FRAME_WIDTH, options_.width_px);
  cap.set(cv::CAP_PROP_FRAME_HEIGHT, options_.height_px);
  s.fourcc = FourccText(cap.get(cv::CAP_PROP_FOURCC));
  if (s.fourcc != options_.fourcc) warn(fmt::format("fourcc did not stick: asked {}, the device uses {}", options_.fourcc, s.fourcc));
  s.width_px = static_cast<int>(cap.get(cv::CAP_PROP_FRAME_WIDTH));
  s.height_px = static_cast<int>(cap.get(cv::CAP_PROP_FRAME_HEIGHT));
  if (s.width_px != options_.width_px || s.height_px != options_.height_px)
    warn(fmt::format("resolution did not stick: asked {}x{}, the device uses {}x{}", options_.width_px,
                     options_.height_px, s.width_px, s.height_px));
  set(cv::CAP_PROP_BUFFERSIZE, "buffer size", options_.buffer_size, 0.5);
  if (const double fps = cap.get(cv::CAP_PROP_FPS); fps > 0) s.fps = fps;

  if (options_.exposure) {
    // V4L2_CID_EXPOSURE_AUTO: 1 = manual (OpenCV's V4L2 backend passes the value through).
    if (set(cv::CAP_PROP_AUTO_EXPOSURE, "auto_exposure (manual = 1)", 1, 0.01)) {
      s.exposure = set(cv::CAP_PROP_EXPOSURE, "exposure", *options_.exposure, 0.5 + 0.01 * *options_.exposure);
      s.exposure_locked = s.exposure.has_value();
    }
  } else {
    warn("exposure is automatic (set exposure in the camera configuration to lock it for a scan)");
  }
  if (options_.gain) s.gain = set(cv::CAP_PROP_GAIN, "gain", *options_.gain, 0.5);
  if (options_.white_balance_k) {
    if (set(cv::CAP_PROP_AUTO_WB, "auto_wb (off = 0)", 0, 0.01)) {
      s.white_balance_k = set(cv::CAP_PROP_WB_TEMPERATURE, "white_balance_temperature", *options_.white_balance_k, 1);
      s.white_balance_locked = s.white_balance_k.has_value();
    }
  } else {
    warn("white balance is automatic (set white_balance_k to lock it for a scan)");
  }
  if (options_.require_locked && !s.warnings.empty())
    throw CameraError(fmt::format("camera {} did not take its settings: {}", path, s.warnings.front()),
                      "check what the camera supports with `v4l2-ctl -d " + path + " --list-ctrls-menus`, or set "
                      "require_locked: false to accept it");
  settings_ = s;
  // One frame proves the stream runs.
  cv::Mat probe;
  if (!cap.read(probe) || probe.empty()) {
    cap.release();
    throw CameraError(fmt::format("camera {} opened but delivered no frame", path),
                      std::string("try another fourcc (MJPG/YUYV) or resolution; ") + kListHint);
  }
  if (probe.cols != s.width_px || probe.rows != s.height_px) {
    settings_.width_px = probe.cols;
    settings_.height_px = probe.rows;
  }
  spdlog::info("camera {}: {}x{} {} {}", path, settings_.width_px, settings_.height_px, settings_.fourcc,
               settings_.exposure_locked ? "exposure locked" : "exposure auto");
}

void V4l2Camera::Flush(std::chrono::nanoseconds not_before, int max_grabs) {
  cv::VideoCapture& cap = impl_->cap;
  impl_->fresh_grabbed = false;
  const bool comparable = dynamic_cast<const fw::SteadyClock*>(&clock_) != nullptr;
  for (int i = 0; i < max_grabs; ++i) {
    if (!cap.grab())
      throw CameraError(fmt::format("camera {} stopped delivering frames (unplugged?)", settings_.device), kListHint);
    const double ms = cap.get(cv::CAP_PROP_POS_MSEC);
    if (comparable && ms > 0 && std::chrono::nanoseconds(static_cast<int64_t>(ms * 1e6)) >= not_before) {
      impl_->fresh_grabbed = true;  // this one was exposed after the settle time: keep it
      return;
    }
  }
}

Frame V4l2Camera::Capture() {
  cv::VideoCapture& cap = impl_->cap;
  if (!cap.isOpened()) throw CameraError("camera " + options_.device + " is not open", "call Open() first");
  cv::Mat m;
  const bool ok = impl_->fresh_grabbed ? cap.retrieve(m) : cap.read(m);
  impl_->fresh_grabbed = false;
  if (!ok || m.empty())
    throw CameraError(fmt::format("camera {} delivered no frame (unplugged?)", settings_.device), kListHint);
  Frame f;
  const double ms = cap.get(cv::CAP_PROP_POS_MSEC);
  const bool comparable = dynamic_cast<const fw::SteadyClock*>(&clock_) != nullptr;
  f.timestamp = comparable && ms > 0 ? std::chrono::nanoseconds(static_cast<int64_t>(ms * 1e6)) : clock_.Now();
  if (m.type() == CV_8UC1)
    cv::cvtColor(m, f.image, cv::COLOR_GRAY2BGR);
  else if (m.type() == CV_8UC4)
    cv::cvtColor(m, f.image, cv::COLOR_BGRA2BGR);
  else
    f.image = m;
  f.sequence = sequence_++;
  f.settings = settings_;
  return f;
}

void V4l2Camera::Close() {
  if (impl_ && impl_->cap.isOpened()) impl_->cap.release();
}

}  // namespace ngarig::acq
