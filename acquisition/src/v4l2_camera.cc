// The V4L2 camera on the kernel's interface itself (linux/videodev2.h: memory-mapped streaming I/O),
// not through cv::VideoCapture: OpenCV's capture re-queues after a failed VIDIOC_QBUF, passes a
// buffer the driver flagged V4L2_BUF_FLAG_ERROR on as a good frame, and hides errno, so a scan could
// neither name a fault nor keep a corrupt frame out of the session (measured on vivid, issue #21).
// OpenCV still decodes (MJPG) and converts (YUYV, UYVY, RGB, grey) the frames.
#include "ngarig/acquisition/v4l2_camera.h"

#include <fcntl.h>
#include <fmt/format.h>
#include <linux/videodev2.h>
#include <poll.h>
#include <spdlog/spdlog.h>
#include <sys/ioctl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "ngarig/acquisition/errors.h"

namespace ngarig::acq {

namespace {
constexpr const char* kListHint =
    "check which cameras exist with `v4l2-ctl --list-devices` (package v4l-utils), that the camera is plugged "
    "in, and that this user may open it (group 'video')";
// Frames in a row that do not decode (short, or not a JPEG) before the camera counts as failed.
constexpr int kMaxUndecodableInARow = 3;

std::string FourccText(uint32_t c) {
  std::string s;
  for (int i = 0; i < 4; ++i) {
    const char ch = static_cast<char>((c >> (8 * i)) & 0xFF);
    s += (ch >= 32 && ch < 127) ? ch : '?';
  }
  while (!s.empty() && s.back() == ' ') s.pop_back();
  return s;
}

uint32_t FourccCode(const std::string& s) {
  return v4l2_fourcc(s[0], s[1], s[2], s[3]);
}

// The pixel formats this backend converts to BGR, most preferred first after the requested one
// (compressed MJPG keeps USB bandwidth low; the rest are uncompressed).
const uint32_t kDecodable[] = {V4L2_PIX_FMT_MJPEG, V4L2_PIX_FMT_JPEG, V4L2_PIX_FMT_YUYV, V4L2_PIX_FMT_UYVY,
                               V4L2_PIX_FMT_BGR24, V4L2_PIX_FMT_RGB24, V4L2_PIX_FMT_GREY};

int Xioctl(int fd, unsigned long request, void* arg) {
  int r;
  do r = ::ioctl(fd, request, arg);
  while (r == -1 && errno == EINTR);
  return r;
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
  if (frame_timeout_ms < 50 || frame_timeout_ms > 60000)
    bad(fmt::format("frame_timeout_ms must be in 50..60000 ms, got {}", frame_timeout_ms));
  if (flagged_frames_tolerated < 0 || flagged_frames_tolerated > 100)
    bad(fmt::format("flagged_frames_tolerated must be in 0..100, got {}", flagged_frames_tolerated));
}

std::optional<int> V4l2CameraOptions::Index() const {
  if (device.empty() || device.size() > 2) return std::nullopt;
  for (char c : device)
    if (c < '0' || c > '9') return std::nullopt;
  const int i = std::stoi(device);
  return i <= 63 ? std::optional<int>(i) : std::nullopt;
}

struct V4l2Camera::Impl {
  struct Mapped {
    void* start = MAP_FAILED;
    std::size_t length = 0;
  };
  int fd = -1;
  std::string path;
  std::vector<Mapped> buffers;
  uint32_t pixfmt = 0;
  int width = 0, height = 0, bytes_per_line = 0;
  bool streaming = false;
  bool holding = false;  // `held` is dequeued (Flush found it fresh, or Capture is decoding it)
  int flagged_tolerated = 0;
  v4l2_buffer held{};
  int flagged_in_a_row = 0;
  int64_t flagged_total = 0;

  [[noreturn]] void Fail(const std::string& what, int e) const {
    const std::string fault = e == ENODEV ? "the device is gone (ENODEV: unplugged or disconnected)"
                              : e == EIO  ? "the driver reported a streaming error (EIO)"
                                          : std::strerror(e);
    throw CameraError(fmt::format("camera {}: {} failed: {}", path, what, fault), kListHint, e);
  }

  void Queue(v4l2_buffer& b) {
    if (Xioctl(fd, VIDIOC_QBUF, &b) == -1) Fail("VIDIOC_QBUF (returning a buffer to the driver)", errno);
  }

  // Dequeues the next good buffer into `held` (returning the one held before), within the timeout.
  void Grab(int timeout_ms) {
    if (holding) {
      holding = false;
      Queue(held);
    }
    while (true) {
      pollfd p{fd, POLLIN, 0};
      int r;
      do r = ::poll(&p, 1, timeout_ms);
      while (r == -1 && errno == EINTR);
      if (r == -1) Fail("poll", errno);
      if (r == 0)
        throw CameraError(fmt::format("camera {} delivered no frame within {} ms (frame_timeout_ms): the stream "
                                      "stalled",
                                      path, timeout_ms),
                          kListHint, ETIMEDOUT);
      v4l2_buffer b{};
      b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
      b.memory = V4L2_MEMORY_MMAP;
      if (Xioctl(fd, VIDIOC_DQBUF, &b) == -1) {
        if (errno == EAGAIN) continue;
        Fail("VIDIOC_DQBUF (taking a frame)", errno);
      }
      if (b.index >= buffers.size()) Fail("VIDIOC_DQBUF (a buffer index out of range)", EINVAL);
      if (b.flags & V4L2_BUF_FLAG_ERROR) {
        ++flagged_total;
        Queue(b);
        if (++flagged_in_a_row > flagged_tolerated)
          throw CameraError(
              fmt::format("camera {}: frame {} flagged V4L2_BUF_FLAG_ERROR by the driver (corrupt data){}", path,
                          b.sequence,
                          flagged_in_a_row > 1 ? fmt::format(", {} in a row", flagged_in_a_row) : std::string()),
              fmt::format("check the cable and the USB bandwidth (a lower resolution or MJPG), then resume; "
                          "flagged_frames_tolerated: N drops up to N such frames in a row (now {})",
                          flagged_tolerated),
              EIO);
        spdlog::warn("camera {}: frame {} flagged V4L2_BUF_FLAG_ERROR by the driver (corrupt data): dropped "
                     "({} of {} tolerated in a row)",
                     path, b.sequence, flagged_in_a_row, flagged_tolerated);
        continue;
      }
      flagged_in_a_row = 0;
      held = b;
      holding = true;
      return;
    }
  }

  std::chrono::nanoseconds HeldTimestamp() const {
    return std::chrono::seconds(held.timestamp.tv_sec) + std::chrono::microseconds(held.timestamp.tv_usec);
  }
  bool HeldMonotonic() const {
    return (held.flags & V4L2_BUF_FLAG_TIMESTAMP_MASK) == V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC &&
           (held.timestamp.tv_sec != 0 || held.timestamp.tv_usec != 0);
  }

  // The held buffer as 8-bit BGR; an empty Mat when its data cannot be a whole frame (short or undecodable).
  cv::Mat Decode() const {
    const auto* data = static_cast<const uint8_t*>(buffers[held.index].start);
    const std::size_t used = held.bytesused;
    cv::Mat out;
    auto raw = [&](int type, int bpp) -> cv::Mat {
      const int stride = bytes_per_line > 0 ? bytes_per_line : width * bpp;
      if (used < static_cast<std::size_t>(stride) * static_cast<std::size_t>(height - 1) +
                     static_cast<std::size_t>(width * bpp))
        return {};
      return cv::Mat(height, width, type, const_cast<uint8_t*>(data), static_cast<std::size_t>(stride));
    };
    switch (pixfmt) {
      case V4L2_PIX_FMT_MJPEG:
      case V4L2_PIX_FMT_JPEG: {
        if (used == 0) return {};
        const cv::Mat bytes(1, static_cast<int>(used), CV_8UC1, const_cast<uint8_t*>(data));
        out = cv::imdecode(bytes, cv::IMREAD_COLOR);
        break;
      }
      case V4L2_PIX_FMT_YUYV:
        if (cv::Mat m = raw(CV_8UC2, 2); !m.empty()) cv::cvtColor(m, out, cv::COLOR_YUV2BGR_YUYV);
        break;
      case V4L2_PIX_FMT_UYVY:
        if (cv::Mat m = raw(CV_8UC2, 2); !m.empty()) cv::cvtColor(m, out, cv::COLOR_YUV2BGR_UYVY);
        break;
      case V4L2_PIX_FMT_BGR24:
        if (cv::Mat m = raw(CV_8UC3, 3); !m.empty()) out = m.clone();
        break;
      case V4L2_PIX_FMT_RGB24:
        if (cv::Mat m = raw(CV_8UC3, 3); !m.empty()) cv::cvtColor(m, out, cv::COLOR_RGB2BGR);
        break;
      case V4L2_PIX_FMT_GREY:
        if (cv::Mat m = raw(CV_8UC1, 1); !m.empty()) cv::cvtColor(m, out, cv::COLOR_GRAY2BGR);
        break;
      default:
        break;
    }
    return out;
  }

  void Release() {
    if (fd < 0) return;
    if (streaming) {
      int type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
      Xioctl(fd, VIDIOC_STREAMOFF, &type);  // returns every buffer; fails harmlessly on a vanished device
      streaming = false;
    }
    holding = false;
    for (auto& m : buffers)
      if (m.start != MAP_FAILED) ::munmap(m.start, m.length);
    buffers.clear();
    ::close(fd);
    fd = -1;
  }
};

V4l2Camera::V4l2Camera(V4l2CameraOptions options, const fw::Clock& clock)
    : options_(std::move(options)), clock_(clock), impl_(std::make_unique<Impl>()) {}

V4l2Camera::~V4l2Camera() { Close(); }

bool V4l2Camera::IsOpen() const { return impl_->fd >= 0 && impl_->streaming; }

void V4l2Camera::Open() {
  if (IsOpen()) return;  // already open (the CLI opens it first to fail early)
  options_.Check();
  impl_->Release();
  const std::optional<int> index = options_.Index();
  const std::string path = index ? "/dev/video" + std::to_string(*index) : options_.device;
  Impl& im = *impl_;
  im.path = path;
  im.flagged_tolerated = options_.flagged_frames_tolerated;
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
  im.fd = ::open(path.c_str(), O_RDWR | O_NONBLOCK | O_CLOEXEC);
  if (im.fd < 0) {
    const int e = errno;
    throw CameraError(fmt::format("could not open camera {} ({})", path, std::strerror(e)),
                      std::string("is another program using it? ") + kListHint, e);
  }
  try {
    v4l2_capability cap{};
    if (Xioctl(im.fd, VIDIOC_QUERYCAP, &cap) == -1) im.Fail("VIDIOC_QUERYCAP (is it a V4L2 device?)", errno);
    const uint32_t caps = (cap.capabilities & V4L2_CAP_DEVICE_CAPS) ? cap.device_caps : cap.capabilities;
    if (!(caps & V4L2_CAP_VIDEO_CAPTURE) || !(caps & V4L2_CAP_STREAMING))
      throw CameraError(fmt::format("{} ({}, driver {}) is not a video capture device with streaming I/O", path,
                                    reinterpret_cast<const char*>(cap.card), reinterpret_cast<const char*>(cap.driver)),
                        kListHint);

    CameraSettings s;
    s.backend = "v4l2";
    s.device = path;
    auto warn = [&](const std::string& msg) {
      spdlog::warn("camera {}: {}", path, msg);
      s.warnings.push_back(msg);
    };

    // ---- the pixel format: the one asked for if offered, else the best the device offers ----
    std::vector<uint32_t> offered;
    v4l2_fmtdesc d{};
    d.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    for (; Xioctl(im.fd, VIDIOC_ENUM_FMT, &d) == 0; ++d.index) offered.push_back(d.pixelformat);
    auto offers = [&](uint32_t f) { return std::find(offered.begin(), offered.end(), f) != offered.end(); };
    std::string offered_text;
    for (const uint32_t f : offered) offered_text += (offered_text.empty() ? "" : ", ") + FourccText(f);
    uint32_t want = FourccCode(options_.fourcc);
    if (!offers(want)) {
      want = 0;
      for (const uint32_t f : kDecodable)
        if (offers(f)) {
          want = f;
          break;
        }
      if (!want)
        throw CameraError(offered.empty()
                              ? fmt::format("camera {} offers no pixel format at all (a loopback device nothing "
                                            "writes into yet?)",
                                            path)
                              : fmt::format("camera {} offers no pixel format ngarig can read (offers: {}; reads "
                                            "MJPG, YUYV, UYVY, BGR3, RGB3, GREY)",
                                            path, offered_text),
                          kListHint);
    }
    v4l2_format fmt{};
    fmt.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    fmt.fmt.pix.width = static_cast<uint32_t>(options_.width_px);
    fmt.fmt.pix.height = static_cast<uint32_t>(options_.height_px);
    fmt.fmt.pix.pixelformat = want;
    fmt.fmt.pix.field = V4L2_FIELD_NONE;
    if (Xioctl(im.fd, VIDIOC_S_FMT, &fmt) == -1) im.Fail("VIDIOC_S_FMT (setting the format)", errno);
    im.pixfmt = fmt.fmt.pix.pixelformat;
    im.width = static_cast<int>(fmt.fmt.pix.width);
    im.height = static_cast<int>(fmt.fmt.pix.height);
    im.bytes_per_line = static_cast<int>(fmt.fmt.pix.bytesperline);
    if (std::find(std::begin(kDecodable), std::end(kDecodable), im.pixfmt) == std::end(kDecodable))
      throw CameraError(fmt::format("camera {} switched to pixel format {}, which ngarig cannot read", path,
                                    FourccText(im.pixfmt)),
                        kListHint);
    s.fourcc = FourccText(im.pixfmt);
    if (s.fourcc != options_.fourcc)
      warn(fmt::format("fourcc did not stick: asked {}, the device uses {} (it offers {})", options_.fourcc, s.fourcc,
                       offered_text));
    s.width_px = im.width;
    s.height_px = im.height;
    if (s.width_px != options_.width_px || s.height_px != options_.height_px)
      warn(fmt::format("resolution did not stick: asked {}x{}, the device uses {}x{}", options_.width_px,
                       options_.height_px, s.width_px, s.height_px));
    // The fastest frame rate the device offers for this format and size (drivers often start slow):
    // the flush after each move waits for a frame exposed after the settle time.
    {
      v4l2_frmivalenum iv{};
      iv.pixel_format = im.pixfmt;
      iv.width = fmt.fmt.pix.width;
      iv.height = fmt.fmt.pix.height;
      double best_s = 0;
      v4l2_fract best{};
      for (; Xioctl(im.fd, VIDIOC_ENUM_FRAMEINTERVALS, &iv) == 0; ++iv.index) {
        const v4l2_fract f = iv.type == V4L2_FRMIVAL_TYPE_DISCRETE ? iv.discrete : iv.stepwise.min;
        if (f.denominator == 0) continue;
        const double sec = static_cast<double>(f.numerator) / f.denominator;
        if (best_s == 0 || sec < best_s) best_s = sec, best = f;
        if (iv.type != V4L2_FRMIVAL_TYPE_DISCRETE) break;
      }
      v4l2_streamparm want_parm{};
      want_parm.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
      if (best_s > 0 && Xioctl(im.fd, VIDIOC_G_PARM, &want_parm) == 0 &&
          (want_parm.parm.capture.capability & V4L2_CAP_TIMEPERFRAME)) {
        want_parm.parm.capture.timeperframe = best;
        if (Xioctl(im.fd, VIDIOC_S_PARM, &want_parm) == -1)
          warn(fmt::format("frame rate did not stick: asked {:.1f} fps ({})", 1.0 / best_s, std::strerror(errno)));
      }
    }
    v4l2_streamparm parm{};
    parm.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    if (Xioctl(im.fd, VIDIOC_G_PARM, &parm) == 0 && parm.parm.capture.timeperframe.numerator > 0)
      s.fps = static_cast<double>(parm.parm.capture.timeperframe.denominator) /
              parm.parm.capture.timeperframe.numerator;

    // ---- controls: set, then read back ----
    // Returns the value the device reports after setting; nullopt (with a warning) when the control
    // is missing, disabled, refused or reads back otherwise.
    auto set = [&](uint32_t id, const char* name, int64_t value, double tol) -> std::optional<double> {
      v4l2_queryctrl q{};
      q.id = id;
      if (Xioctl(im.fd, VIDIOC_QUERYCTRL, &q) == -1 || (q.flags & V4L2_CTRL_FLAG_DISABLED)) {
        warn(fmt::format("{} did not stick: the device has no such control", name));
        return std::nullopt;
      }
      v4l2_control c{id, static_cast<int32_t>(value)};
      const bool ok = Xioctl(im.fd, VIDIOC_S_CTRL, &c) == 0;
      const int set_errno = ok ? 0 : errno;
      v4l2_control g{id, 0};
      const bool read = Xioctl(im.fd, VIDIOC_G_CTRL, &g) == 0;
      if (!ok || !read || !(std::abs(static_cast<double>(g.value) - static_cast<double>(value)) <= tol)) {
        warn(fmt::format("{} did not stick: asked {}, the device reports {}{}", name, value,
                         read ? std::to_string(g.value) : std::string("nothing"),
                         ok ? "" : fmt::format(" (the driver refused it: {})", std::strerror(set_errno))));
        return std::nullopt;
      }
      return static_cast<double>(g.value);
    };
    if (options_.exposure) {
      if (set(V4L2_CID_EXPOSURE_AUTO, "auto_exposure (manual = 1)", V4L2_EXPOSURE_MANUAL, 0.01)) {
        s.exposure = set(V4L2_CID_EXPOSURE_ABSOLUTE, "exposure", std::llround(*options_.exposure),
                         0.5 + 0.01 * *options_.exposure);
        s.exposure_locked = s.exposure.has_value();
      }
    } else {
      warn("exposure is automatic (set exposure in the camera configuration to lock it for a scan)");
    }
    if (options_.gain) {
      v4l2_queryctrl q{};
      q.id = V4L2_CID_AUTOGAIN;
      if (Xioctl(im.fd, VIDIOC_QUERYCTRL, &q) == 0 && !(q.flags & V4L2_CTRL_FLAG_DISABLED))
        set(V4L2_CID_AUTOGAIN, "gain_automatic (off = 0)", 0, 0.01);
      s.gain = set(V4L2_CID_GAIN, "gain", std::llround(*options_.gain), 0.5);
    }
    if (options_.white_balance_k) {
      if (set(V4L2_CID_AUTO_WHITE_BALANCE, "auto_wb (off = 0)", 0, 0.01)) {
        s.white_balance_k =
            set(V4L2_CID_WHITE_BALANCE_TEMPERATURE, "white_balance_temperature", std::llround(*options_.white_balance_k), 1);
        s.white_balance_locked = s.white_balance_k.has_value();
      }
    } else {
      warn("white balance is automatic (set white_balance_k to lock it for a scan)");
    }

    // ---- buffers ----
    v4l2_requestbuffers req{};
    req.count = static_cast<uint32_t>(options_.buffer_size);
    req.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    req.memory = V4L2_MEMORY_MMAP;
    if (Xioctl(im.fd, VIDIOC_REQBUFS, &req) == -1) im.Fail("VIDIOC_REQBUFS (allocating buffers)", errno);
    if (req.count == 0) throw CameraError(fmt::format("camera {} gave no buffers", path), kListHint);
    if (static_cast<int>(req.count) != options_.buffer_size)
      warn(fmt::format("buffer size did not stick: asked {}, the device reports {}", options_.buffer_size, req.count));
    for (uint32_t i = 0; i < req.count; ++i) {
      v4l2_buffer b{};
      b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
      b.memory = V4L2_MEMORY_MMAP;
      b.index = i;
      if (Xioctl(im.fd, VIDIOC_QUERYBUF, &b) == -1) im.Fail("VIDIOC_QUERYBUF", errno);
      Impl::Mapped m;
      m.length = b.length;
      m.start = ::mmap(nullptr, b.length, PROT_READ | PROT_WRITE, MAP_SHARED, im.fd, b.m.offset);
      if (m.start == MAP_FAILED) im.Fail("mmap of a frame buffer", errno);
      im.buffers.push_back(m);
    }
    if (options_.require_locked && !s.warnings.empty())
      throw CameraError(fmt::format("camera {} did not take its settings: {}", path, s.warnings.front()),
                        "check what the camera supports with `v4l2-ctl -d " + path + " --list-ctrls-menus`, or set "
                        "require_locked: false to accept it");
    for (uint32_t i = 0; i < req.count; ++i) {
      v4l2_buffer b{};
      b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
      b.memory = V4L2_MEMORY_MMAP;
      b.index = i;
      im.Queue(b);
    }
    int type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    if (Xioctl(im.fd, VIDIOC_STREAMON, &type) == -1) im.Fail("VIDIOC_STREAMON (starting the stream)", errno);
    im.streaming = true;
    settings_ = s;
    // One frame proves the stream runs.
    try {
      im.Grab(options_.frame_timeout_ms);
      if (im.Decode().empty())
        throw CameraError(fmt::format("camera {}: its first frame ({} bytes of {}) could not be decoded", path,
                                      im.held.bytesused, s.fourcc),
                          "try another fourcc (MJPG/YUYV) or resolution");
    } catch (const CameraError& e) {
      throw CameraError(fmt::format("camera {} opened but delivered no frame: {}", path, e.what()),
                        std::string("try another fourcc (MJPG/YUYV) or resolution; ") + kListHint, e.err_no());
    }
  } catch (...) {
    im.Release();
    throw;
  }
  spdlog::info("camera {}: {}x{} {} {}, {} buffer(s)", path, settings_.width_px, settings_.height_px,
               settings_.fourcc, settings_.exposure_locked ? "exposure locked" : "exposure auto", im.buffers.size());
}

void V4l2Camera::Flush(std::chrono::nanoseconds not_before, int max_grabs) {
  Impl& im = *impl_;
  fresh_ = false;
  if (!IsOpen()) throw CameraError("camera " + options_.device + " is not open", "call Open() first");
  const bool comparable = dynamic_cast<const fw::SteadyClock*>(&clock_) != nullptr;
  for (int i = 0; i < max_grabs; ++i) {
    im.Grab(options_.frame_timeout_ms);
    if (comparable && im.HeldMonotonic() && im.HeldTimestamp() >= not_before) {
      fresh_ = true;  // this one was exposed after the settle time: Capture takes it
      return;
    }
  }
}

Frame V4l2Camera::Capture() {
  Impl& im = *impl_;
  if (!IsOpen()) throw CameraError("camera " + options_.device + " is not open", "call Open() first");
  if (!fresh_) im.Grab(options_.frame_timeout_ms);
  fresh_ = false;
  cv::Mat image = im.Decode();
  // A frame whose data cannot be whole (short, or not a JPEG) is replaced, as a flagged one is.
  for (int tries = 0; image.empty(); ++tries) {
    if (tries >= kMaxUndecodableInARow)
      throw CameraError(fmt::format("camera {}: {} frames in a row could not be decoded ({} bytes of {})", im.path,
                                    tries + 1, im.held.bytesused, settings_.fourcc),
                        kListHint, EIO);
    spdlog::warn("camera {}: frame {} could not be decoded ({} bytes of {}): dropped", im.path, im.held.sequence,
                 im.held.bytesused, settings_.fourcc);
    im.Grab(options_.frame_timeout_ms);
    image = im.Decode();
  }
  Frame f;
  const bool comparable = dynamic_cast<const fw::SteadyClock*>(&clock_) != nullptr;
  f.timestamp = comparable && im.HeldMonotonic() ? im.HeldTimestamp() : clock_.Now();
  f.image = std::move(image);
  f.sequence = sequence_++;
  f.settings = settings_;
  // The data is copied out: give the buffer back to the driver now.
  im.holding = false;
  im.Queue(im.held);
  return f;
}

void V4l2Camera::Close() {
  if (impl_) impl_->Release();
  fresh_ = false;
}

}  // namespace ngarig::acq
