#include "ngarig/acquisition/test_camera.h"

#include <fmt/format.h>

#include <cmath>
#include <opencv2/imgproc.hpp>
#include <random>

#include "ngarig/acquisition/errors.h"

namespace ngarig::acq {

const char* CameraFaultName(CameraFault::Kind k) {
  switch (k) {
    case CameraFault::Kind::kBlack: return "black";
    case CameraFault::Kind::kSaturated: return "saturated";
    case CameraFault::Kind::kFrozen: return "frozen";
    case CameraFault::Kind::kBlurred: return "blurred";
    case CameraFault::Kind::kWrongSize: return "wrong_size";
    case CameraFault::Kind::kUnplugged: return "unplugged";
  }
  return "?";
}

CameraFault CameraFault::Parse(const std::string& text) {
  const auto at = text.find('@');
  if (at == std::string::npos)
    throw InputError("camera fault '" + text + "': expected KIND@VIEW[xCOUNT], e.g. black@5 or frozen@3x2");
  const std::string kind = text.substr(0, at);
  CameraFault f;
  bool found = false;
  for (auto k : {Kind::kBlack, Kind::kSaturated, Kind::kFrozen, Kind::kBlurred, Kind::kWrongSize, Kind::kUnplugged})
    if (kind == CameraFaultName(k)) {
      f.kind = k;
      found = true;
    }
  if (!found)
    throw InputError("camera fault '" + text +
                     "': the kind must be black, saturated, frozen, blurred, wrong_size or unplugged");
  std::string rest = text.substr(at + 1);
  try {
    size_t used = 0;
    f.at_view = std::stoi(rest, &used);
    rest = rest.substr(used);
    if (!rest.empty()) {
      if (rest[0] != 'x') throw std::invalid_argument("x");
      f.count = std::stoi(rest.substr(1), &used);
      if (used + 1 != rest.size()) throw std::invalid_argument("trailing");
    }
  } catch (const std::exception&) {
    throw InputError("camera fault '" + text + "': expected KIND@VIEW[xCOUNT] with integers");
  }
  if (f.at_view < 0 || f.count == 0 || f.count < -1) throw InputError("camera fault '" + text + "': bad view or count");
  if (f.kind == Kind::kUnplugged) f.count = -1;
  return f;
}

void TestCameraOptions::Check() const {
  if (width_px < 16 || width_px > 8192) throw InputError(fmt::format("test camera: width_px must be in 16..8192, got {}", width_px));
  if (height_px < 16 || height_px > 8192)
    throw InputError(fmt::format("test camera: height_px must be in 16..8192, got {}", height_px));
}

TestCamera::TestCamera(TestCameraOptions options, std::function<double()> scene_angle_deg, const fw::Clock& clock)
    : options_(std::move(options)), faults_(options_.faults), angle_(std::move(scene_angle_deg)), clock_(clock) {
  options_.Check();
  object_present_ = options_.object_present;
  // The plate's texture: 3600 columns (0.1 deg each) of random coloured 6x6 blocks from a fixed generator
  // (std::mt19937's output is fixed by the standard; distributions are not, so raw bits are used).
  std::mt19937 gen(options_.texture_seed);
  const int rows = 48;
  texture_.create(rows, 3600, CV_8UC3);
  for (int r = 0; r < rows; r += 6)
    for (int c = 0; c < 3600; c += 6) {
      const uint32_t bits = gen();
      const cv::Vec3b col(static_cast<uint8_t>(40 + (bits & 0xFF) % 180), static_cast<uint8_t>(40 + ((bits >> 8) & 0xFF) % 180),
                          static_cast<uint8_t>(40 + ((bits >> 16) & 0xFF) % 180));
      texture_(cv::Rect(c, r, 6, 6)).setTo(cv::Scalar(col[0], col[1], col[2]));
    }
}

void TestCamera::Open() {
  if (options_.fail_open || unplugged_)
    throw CameraError("test camera not found", "check `v4l2-ctl --list-devices` (this is the test camera)", ENOENT);
  open_ = true;
}

void TestCamera::BeginView(const ViewContext& view) {
  view_ = view;
  captures_at_view_ = 0;
  in_object_view_ = view.pass == Pass::kObject;
}

void TestCamera::Flush(std::chrono::nanoseconds, int max_grabs) { flushes_ += max_grabs > 0 ? 1 : 0; }

cv::Mat TestCamera::Render(double angle_deg) const {
  const int W = options_.width_px, H = options_.height_px;
  // Quantise the angle so that equal positions give equal frames.
  const int64_t milli = std::llround(angle_deg * 1000.0);
  const double a = static_cast<double>(milli) / 1000.0;
  cv::Mat img(H, W, CV_8UC3);
  for (int r = 0; r < H; ++r) img.row(r).setTo(cv::Scalar(60 + 80 * r / H, 50 + 60 * r / H, 40 + 40 * r / H));
  // The plate's rim: a band showing half a turn of the texture, shifted by the angle.
  const int band_top = H * 5 / 8, band_h = std::max(8, H / 6);
  const int shift = static_cast<int>(((milli / 100) % 3600 + 3600) % 3600);
  for (int r = 0; r < band_h; ++r) {
    const int tr = r * texture_.rows / band_h;
    for (int x = 0; x < W; ++x) {
      const int tc = (x * 1800 / W + shift) % 3600;
      img.at<cv::Vec3b>(band_top + r, x) = texture_.at<cv::Vec3b>(tr, tc);
    }
  }
  // Markers standing on the plate at fixed azimuths: they move with the angle at sub-pixel precision.
  const cv::Scalar colours[] = {{30, 30, 220}, {30, 200, 30}, {220, 60, 30}, {30, 220, 220}, {220, 30, 220}, {240, 240, 240}};
  const double R = 0.4 * W, cx = 0.5 * W;
  for (int i = 0; i < 6; ++i) {
    const double az = (a + 60.0 * i + 7.0) * CV_PI / 180.0;
    if (std::cos(az) <= 0) continue;  // behind the object
    const double x = cx + R * std::sin(az), y = band_top - 0.08 * H - 0.06 * H * std::cos(az);
    const int radius = std::max(2, static_cast<int>(H * 0.05 * (0.6 + 0.4 * std::cos(az))));
    cv::circle(img, cv::Point(static_cast<int>(std::lround(x * 256)), static_cast<int>(std::lround(y * 256))),
               radius * 256, colours[i], cv::FILLED, cv::LINE_AA, 8);
  }
  if (object_present_) {
    // The object: a block with a stripe that turns with the plate.
    const int ow = W / 5, oh = H / 3, ox = W / 2 - ow / 2, oy = band_top - oh;
    img(cv::Rect(ox, oy, ow, oh)).setTo(cv::Scalar(150, 150, 160));
    const int sx = ox + static_cast<int>(std::lround((0.5 + 0.45 * std::sin(a * CV_PI / 180.0)) * (ow - 4)));
    img(cv::Rect(sx, oy, 4, oh)).setTo(cv::Scalar(20, 20, 120));
  }
  cv::putText(img, fmt::format("{:.1f}", a), cv::Point(4, H / 8 + 4), cv::FONT_HERSHEY_PLAIN, std::max(1.0, H / 240.0),
              cv::Scalar(250, 250, 250), 1, cv::LINE_8);
  return img;
}

Frame TestCamera::Capture() {
  if (!open_) throw CameraError("test camera is not open", "call Open() first");
  const CameraFault* fault = nullptr;
  for (const auto& f : faults_) {
    if (!in_object_view_) break;
    const bool here = view_.index == f.at_view && (f.count < 0 || captures_at_view_ < f.count);
    const bool later = f.count < 0 && view_.index > f.at_view;
    if (here || later) fault = &f;
  }
  ++captures_at_view_;
  ++captures_;
  if (unplugged_ || (fault && fault->kind == CameraFault::Kind::kUnplugged)) {
    unplugged_ = true;
    open_ = false;
    throw CameraError(fmt::format("test camera was unplugged (view {})", view_.index),
                      "check the camera's USB cable, then `ngarig scan --resume SESSION`", ENODEV);
  }
  Frame f;
  f.timestamp = clock_.Now();
  f.sequence = captures_ - 1;
  f.settings = Settings();
  const cv::Mat good = Render(angle_ ? angle_() : 0.0);
  if (!fault) {
    f.image = good;
  } else {
    switch (fault->kind) {
      case CameraFault::Kind::kBlack: f.image = cv::Mat::zeros(good.size(), CV_8UC3); break;
      case CameraFault::Kind::kSaturated: f.image = cv::Mat(good.size(), CV_8UC3, cv::Scalar(255, 255, 255)); break;
      case CameraFault::Kind::kFrozen: f.image = last_.empty() ? good : last_.clone(); break;
      case CameraFault::Kind::kBlurred: cv::GaussianBlur(good, f.image, cv::Size(0, 0), 6.0); break;
      case CameraFault::Kind::kWrongSize: cv::resize(good, f.image, cv::Size(good.cols / 2, good.rows / 2)); break;
      case CameraFault::Kind::kUnplugged: break;
    }
  }
  last_ = f.image.clone();
  return f;
}

CameraSettings TestCamera::Settings() const {
  CameraSettings s;
  s.backend = "test";
  s.device = "test";
  s.width_px = options_.width_px;
  s.height_px = options_.height_px;
  s.exposure = 100;
  s.gain = 0;
  s.white_balance_k = 5000;
  s.exposure_locked = true;
  s.white_balance_locked = true;
  return s;
}

}  // namespace ngarig::acq
