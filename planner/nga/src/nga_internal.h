#pragma once
// Helpers shared by the planner's source files (not installed).
#include <Eigen/Core>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <numbers>
#include <thread>
#include <vector>

#include "ngarig/util/parallel.h"
#include "ngarig/util/units.h"

namespace ngarig::planner::detail {

constexpr double kDeg = util::kRadPerDeg;  // ngarig/util/units.h

// An orthonormal pair (e1, e2) spanning the plane perpendicular to unit u; deterministic in u.
inline void PlaneBasis(const Eigen::Vector3d& u, Eigen::Vector3d* e1, Eigen::Vector3d* e2) {
  const Eigen::Vector3d a = std::abs(u.x()) <= std::abs(u.y()) && std::abs(u.x()) <= std::abs(u.z())
                                ? Eigen::Vector3d::UnitX()
                                : (std::abs(u.y()) <= std::abs(u.z()) ? Eigen::Vector3d::UnitY()
                                                                      : Eigen::Vector3d::UnitZ());
  *e1 = u.cross(a).normalized();
  *e2 = u.cross(*e1);
}

// Runs task(k) for k in [0, tasks) on TBB with up to one worker per core (at most 8). Each task must write
// only its own outputs, so the result does not depend on the worker count. An exception in a task is
// rethrown here (TBB cancels the rest).
template <class Task>
void ParallelTasks(int tasks, Task&& task) {
  const int workers = std::clamp(static_cast<int>(std::thread::hardware_concurrency()), 1, std::min(8, std::max(1, tasks)));
  util::ParallelFor(workers, tasks, task);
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
