#include "ngarig/calib/camera.h"

#include <Eigen/LU>
#include <cmath>

namespace ngarig::calib {

void CameraIntrinsics::Check() const {
  auto bad = [](const std::string& field, const std::string& why) {
    throw InputError("camera intrinsics: " + field + " " + why);
  };
  if (width_px <= 0 || width_px > 20000) bad("width_px", "must be in 1..20000, got " + std::to_string(width_px));
  if (height_px <= 0 || height_px > 20000) bad("height_px", "must be in 1..20000, got " + std::to_string(height_px));
  if (!(fx_px > 0) || !std::isfinite(fx_px)) bad("fx_px", "must be a positive finite number");
  if (!(fy_px > 0) || !std::isfinite(fy_px)) bad("fy_px", "must be a positive finite number");
  if (!std::isfinite(cx_px) || cx_px < -0.5 || cx_px > width_px - 0.5) bad("cx_px", "must lie on the image");
  if (!std::isfinite(cy_px) || cy_px < -0.5 || cy_px > height_px - 0.5) bad("cy_px", "must lie on the image");
  for (double d : {k1, k2, p1, p2, k3})
    if (!std::isfinite(d)) bad("distortion", "coefficients must be finite");
}

Eigen::Vector2d CameraIntrinsics::Distort(const Eigen::Vector2d& xn) const {
  const double x = xn.x(), y = xn.y();
  const double r2 = x * x + y * y;
  const double radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3));
  return {x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x), y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y};
}

Eigen::Vector2d CameraIntrinsics::Undistort(const Eigen::Vector2d& xd) const {
  Eigen::Vector2d x = xd;
  for (int it = 0; it < 20; ++it) {  // cv::undistortPoints' fixed-point scheme
    const double r2 = x.squaredNorm();
    const double radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3));
    const Eigen::Vector2d delta(2 * p1 * x.x() * x.y() + p2 * (r2 + 2 * x.x() * x.x()),
                                p1 * (r2 + 2 * x.y() * x.y()) + 2 * p2 * x.x() * x.y());
    x = (xd - delta) / radial;
  }
  // Newton polish with a numeric Jacobian: brings the round trip to ~1e-12.
  for (int it = 0; it < 3; ++it) {
    const Eigen::Vector2d r = Distort(x) - xd;
    if (r.norm() < 1e-15) break;
    constexpr double h = 1e-7;
    Eigen::Matrix2d J;
    J.col(0) = (Distort(x + Eigen::Vector2d(h, 0)) - Distort(x - Eigen::Vector2d(h, 0))) / (2 * h);
    J.col(1) = (Distort(x + Eigen::Vector2d(0, h)) - Distort(x - Eigen::Vector2d(0, h))) / (2 * h);
    x -= J.inverse() * r;
  }
  return x;
}

std::optional<Eigen::Vector2d> CameraIntrinsics::Project(const Eigen::Vector3d& p) const {
  if (!(p.z() > 0)) return std::nullopt;
  const Eigen::Vector2d d = Distort({p.x() / p.z(), p.y() / p.z()});
  return Eigen::Vector2d(fx_px * d.x() + cx_px, fy_px * d.y() + cy_px);
}

Eigen::Vector3d CameraIntrinsics::Unproject(const Eigen::Vector2d& px) const {
  const Eigen::Vector2d xn = Undistort({(px.x() - cx_px) / fx_px, (px.y() - cy_px) / fy_px});
  return Eigen::Vector3d(xn.x(), xn.y(), 1.0).normalized();
}

bool CameraIntrinsics::InImage(const Eigen::Vector2d& px) const {
  return px.x() >= -0.5 && px.y() >= -0.5 && px.x() < width_px - 0.5 && px.y() < height_px - 0.5;
}

}  // namespace ngarig::calib
