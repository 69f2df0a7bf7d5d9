// The simulated drive's motion profile: a time-optimal trapezoid (acceleration, cruise,
// deceleration) from any position and velocity to rest at a target, in closed form.
#include <algorithm>
#include <cmath>

#include "sim_drive_impl.h"

namespace ngarig::sim {
namespace {
constexpr double kEps = 1e-9;
}

void MotionProfile::Push(double dur, double a) {
  if (!(dur > 0)) return;
  segs_.push_back({duration_, dur, p_, v_, a});
  p_ += v_ * dur + 0.5 * a * dur * dur;
  v_ += a * dur;
  duration_ += dur;
}

MotionProfile MotionProfile::Hold(double p) {
  MotionProfile m;
  m.p_ = m.end_ = p;
  return m;
}

MotionProfile MotionProfile::Stop(double p0, double v0, double dec) {
  MotionProfile m;
  m.p_ = p0;
  m.v_ = v0;
  if (std::fabs(v0) > kEps) m.Push(std::fabs(v0) / dec, v0 > 0 ? -dec : dec);
  m.v_ = 0;
  m.end_ = m.p_;
  return m;
}

MotionProfile MotionProfile::ToTarget(double p0, double v0, double target, double vmax, double acc, double dec) {
  MotionProfile m;
  m.p_ = p0;
  m.v_ = v0;
  // At most: brake (moving away, or too fast to stop in time), then a trapezoid.
  for (int pass = 0; pass < 4; ++pass) {
    const double s = target - m.p_;
    if (std::fabs(s) < kEps && std::fabs(m.v_) < kEps) break;
    double dir = s > 0 ? 1.0 : -1.0;
    if (std::fabs(s) < kEps) dir = m.v_ > 0 ? -1.0 : 1.0;  // at the target but moving: brake, come back
    const double u = m.v_ * dir;  // speed towards the target
    const double d = std::fabs(s);
    if (u < -kEps) {  // moving away: brake to rest first
      m.Push(-u / dec, dir * dec);
      m.v_ = 0;
      continue;
    }
    if (u * u / (2 * dec) > d + 1e-7) {  // cannot stop before the target: brake, then come back
      m.Push(u / dec, -dir * dec);
      m.v_ = 0;
      continue;
    }
    const double u0 = std::max(u, 0.0);
    if (u0 > vmax) {  // faster than the profile velocity: slow down to it, cruise, stop
      const double d1 = (u0 * u0 - vmax * vmax) / (2 * dec);
      const double cruise = std::max(0.0, d - d1 - vmax * vmax / (2 * dec));
      m.Push((u0 - vmax) / dec, -dir * dec);
      m.Push(cruise / vmax, 0);
      m.Push(vmax / dec, -dir * dec);
    } else {
      double vp = std::sqrt((d + u0 * u0 / (2 * acc)) / (1 / (2 * acc) + 1 / (2 * dec)));
      double cruise = 0;
      if (vp > vmax) {
        vp = vmax;
        cruise = std::max(0.0, d - (vmax * vmax - u0 * u0) / (2 * acc) - vmax * vmax / (2 * dec));
      }
      m.Push((vp - u0) / acc, dir * acc);
      m.Push(cruise / vp, 0);
      m.Push(vp / dec, -dir * dec);
    }
    break;
  }
  m.v_ = 0;
  m.p_ = target;
  m.end_ = target;
  return m;
}

void MotionProfile::Sample(double t, double* p, double* v, double* a) const {
  if (segs_.empty() || t >= duration_) {
    *p = end_;
    *v = 0;
    *a = 0;
    return;
  }
  if (t < 0) t = 0;
  // Few segments (<= 7): a linear scan is fine.
  const Segment* s = &segs_.front();
  for (const Segment& g : segs_)
    if (g.t0 <= t) s = &g;
  const double tau = t - s->t0;
  *p = s->p0 + s->v0 * tau + 0.5 * s->a * tau * tau;
  *v = s->v0 + s->a * tau;
  *a = s->a;
}

}  // namespace ngarig::sim
