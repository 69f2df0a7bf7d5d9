#include "ngarig/sim/render_camera.h"

#include <cmath>
#include <stdexcept>
#include <string>

namespace ngarig::sim {

void SimCameraOptions::Check() const {
  if (!(exposure_ms >= 0 && exposure_ms <= 10000))
    throw std::invalid_argument("sim camera: exposure_ms must be in 0..10000, got " + std::to_string(exposure_ms));
  if (motion_subframes < 1 || motion_subframes > 256)
    throw std::invalid_argument("sim camera: motion_subframes must be in 1..256, got " + std::to_string(motion_subframes));
}

SimCamera::AngleAt SimCamera::Constant(std::function<double()> angle_now) {
  if (!angle_now) throw std::invalid_argument("sim camera: the angle callback is empty");
  return [f = std::move(angle_now)](std::chrono::duration<double>) { return f(); };
}

SimCamera::SimCamera(std::shared_ptr<const Scene> scene, AngleAt angle_at, SimCameraOptions options)
    : renderer_(std::move(scene)), angle_at_(std::move(angle_at)), options_(options) {
  options_.Check();
  if (!angle_at_) throw std::invalid_argument("sim camera: the angle callback is empty");
}

cv::Mat SimCamera::Capture() {
  CaptureInfo info;
  info.sequence = sequence_;
  info.seed = options_.seed + static_cast<uint64_t>(sequence_);
  ++sequence_;
  const int n = options_.motion_subframes;
  const double exposure_s = options_.exposure_ms / 1000.0;
  // sub-frame k samples the middle of its slice of the exposure
  for (int k = 0; k < n; ++k) {
    const double a = angle_at_(std::chrono::duration<double>(exposure_s * (k + 0.5) / n));
    if (!std::isfinite(a)) throw std::invalid_argument("sim camera: the angle callback returned a non-finite angle");
    info.angles_deg.push_back(a);
  }
  double lo = info.angles_deg.front(), hi = lo, sum = 0;
  for (double a : info.angles_deg) lo = std::min(lo, a), hi = std::max(hi, a), sum += a;
  info.mean_angle_deg = sum / n;
  LinearFrame acc;
  if (hi - lo < 1e-9) {  // no motion: one render
    info.angles_deg.assign(1, info.angles_deg.front());
    acc = options_.object ? renderer_.RenderLinear(info.mean_angle_deg) : renderer_.RenderBackground(info.mean_angle_deg);
  } else {
    info.blurred = true;
    for (int k = 0; k < n; ++k) {
      const LinearFrame f =
          options_.object ? renderer_.RenderLinear(info.angles_deg[k]) : renderer_.RenderBackground(info.angles_deg[k]);
      if (k == 0) {
        acc.radiance = f.radiance.clone();
        acc.coverage = f.coverage.clone();
      } else {
        acc.radiance += f.radiance;
        acc.coverage += f.coverage;
      }
    }
    acc.radiance /= n;
    acc.coverage /= n;
  }
  info.coverage = acc.coverage;
  cv::Mat image = renderer_.Expose(acc.radiance, info.seed);
  last_ = std::move(info);
  return image;
}

}  // namespace ngarig::sim
