#pragma once
// Helpers shared by the planner's source files (not installed).
#include <Eigen/Core>
#include <chrono>
#include <cmath>
#include <numbers>

namespace ngarig::planner::detail {

constexpr double kDeg = std::numbers::pi / 180.0;

// An orthonormal pair (e1, e2) spanning the plane perpendicular to unit u; deterministic in u.
inline void PlaneBasis(const Eigen::Vector3d& u, Eigen::Vector3d* e1, Eigen::Vector3d* e2) {
  const Eigen::Vector3d a = std::abs(u.x()) <= std::abs(u.y()) && std::abs(u.x()) <= std::abs(u.z())
                                ? Eigen::Vector3d::UnitX()
                                : (std::abs(u.y()) <= std::abs(u.z()) ? Eigen::Vector3d::UnitY()
                                                                      : Eigen::Vector3d::UnitZ());
  *e1 = u.cross(a).normalized();
  *e2 = u.cross(*e1);
}

class Stopwatch {
 public:
  Stopwatch() : start_(std::chrono::steady_clock::now()) {}
  double Lap() {  // ms since the last lap (or construction)
    const auto now = std::chrono::steady_clock::now();
    const double ms = std::chrono::duration<double, std::milli>(now - start_).count();
    start_ = now;
    return ms;
  }

 private:
  std::chrono::steady_clock::time_point start_;
};

}  // namespace ngarig::planner::detail
