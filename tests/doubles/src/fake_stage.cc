#include "ngarig/acquisition/fake_stage.h"

#include <fmt/format.h>

#include <cmath>

#include "ngarig/acquisition/errors.h"
#include "ngarig/firmware_iface/error.h"

namespace ngarig::acq {

using std::chrono::nanoseconds;

namespace {
nanoseconds Seconds(double s) { return nanoseconds(static_cast<int64_t>(std::llround(s * 1e9))); }
double ToSeconds(nanoseconds d) { return static_cast<double>(d.count()) * 1e-9; }
}  // namespace

void FakeStageOptions::Check() const {
  if (!(max_speed_deg_s > 0)) throw InputError("fake stage: max_speed_deg_s must be > 0");
  if (!(accel_deg_s2 > 0)) throw InputError("fake stage: accel_deg_s2 must be > 0");
  if (!(home_time_s >= 0)) throw InputError("fake stage: home_time_s must be >= 0");
  if (!std::isfinite(start_deg)) throw InputError("fake stage: start_deg must be finite");
}

FakeStage::FakeStage(FakeStageOptions options, const fw::Clock& clock, Sleeper sleep)
    : options_(options), clock_(clock), sleep_(std::move(sleep)) {
  options_.Check();
  from_deg_ = target_deg_ = options_.start_deg;
  lost_ = options_.position_lost;
  start_ = clock_.Now();
}

void FakeStage::Connect() {
  if (options_.fail_connect)
    throw fw::CanTimeoutError("fake drive did not answer on the bus", "check the drive's power and CAN wiring");
  connected_ = true;
}

nanoseconds FakeStage::MoveDuration(double distance_deg) const {
  const double d = std::abs(distance_deg), v = options_.max_speed_deg_s, a = options_.accel_deg_s2;
  if (d == 0) return nanoseconds{0};
  if (d >= v * v / a) return Seconds(2 * v / a + (d - v * v / a) / v);
  return Seconds(2 * std::sqrt(d / a));
}

double FakeStage::ProfileAt(nanoseconds t) const {
  if (stopped_ || faulted_) return stopped_at_deg_;
  const double dist = target_deg_ - from_deg_;
  const double D = std::abs(dist);
  if (D == 0) return target_deg_;
  const double T = ToSeconds(duration_);
  double tau = ToSeconds(t - start_);
  if (current_move_ >= 0 && current_move_ == options_.hang_at_move) tau = std::min(tau, T / 3);  // stuck
  if (tau <= 0) return from_deg_;
  if (tau >= T) return target_deg_;
  const double v = options_.max_speed_deg_s, a = options_.accel_deg_s2;
  double ta, vp;
  if (D >= v * v / a) {
    ta = v / a;
    vp = v;
  } else {
    ta = T / 2;
    vp = a * ta;
  }
  double s;
  if (tau < ta) s = 0.5 * a * tau * tau;
  else if (tau < T - ta) s = 0.5 * a * ta * ta + vp * (tau - ta);
  else s = D - 0.5 * a * (T - tau) * (T - tau);
  return from_deg_ + (dist > 0 ? s : -s);
}

void FakeStage::Home() {
  if (!connected_) throw fw::HardwareError("fake drive: Home() before Connect()", "connect first");
  if (faulted_) throw fw::HardwareError("fake drive is in fault state", "reset the drive fault");
  ++homings_;
  if (options_.home_time_s > 0) sleep_(Seconds(options_.home_time_s));
  motion_time_ += Seconds(options_.home_time_s);
  from_deg_ = target_deg_ = 0;
  duration_ = nanoseconds{0};
  stopped_ = false;
  lost_ = false;
  start_ = clock_.Now();
}

void FakeStage::MoveToDeg(double target_deg) {
  if (!connected_) throw fw::HardwareError("fake drive: MoveToDeg() before Connect()", "connect first");
  if (faulted_) throw fw::HardwareError("fake drive is in fault state", "reset the drive fault");
  const int n = moves_++;
  if (n == options_.reject_at_move)
    throw fw::HardwareError(fmt::format("fake drive refused the move to {:.3f} deg (fault 0x7500)", target_deg),
                            "check the drive's fault log");
  const nanoseconds now = clock_.Now();
  from_deg_ = ProfileAt(now);
  stopped_ = false;
  target_deg_ = target_deg;
  start_ = now;
  duration_ = MoveDuration(target_deg_ - from_deg_);
  current_move_ = n;
  motion_time_ += duration_;
}

bool FakeStage::WaitSettled(nanoseconds timeout) {
  if (faulted_) throw fw::HardwareError("fake drive is in fault state", "reset the drive fault");
  const nanoseconds now = clock_.Now();
  const nanoseconds end = start_ + duration_;
  const bool fault = current_move_ == options_.fault_at_move, reboot = current_move_ == options_.reboot_at_move;
  if ((fault || reboot) && !stopped_) {
    const nanoseconds at = start_ + duration_ / 2;
    if (now + timeout < at) {
      sleep_(timeout);
      return false;
    }
    if (at > now) sleep_(at - now);
    stopped_at_deg_ = ProfileAt(at);
    if (fault) {
      faulted_ = true;
      throw fw::HardwareError(fmt::format("drive fault during the move to {:.3f} deg (following error, fake)", target_deg_),
                              "check the mechanics for a blockage, then reset the drive fault");
    }
    lost_ = true;
    stopped_ = true;
    stopped_at_deg_ = 0;  // a rebooted drive counts from 0 again
    throw fw::CanTimeoutError(fmt::format("drive rebooted during the move to {:.3f} deg (fake); its position is lost",
                                          target_deg_),
                              "check the drive's supply, then resume (the scan re-homes)");
  }
  if (current_move_ >= 0 && current_move_ == options_.hang_at_move && !stopped_) {
    sleep_(timeout);
    return false;
  }
  if (stopped_ || now >= end) return true;
  const nanoseconds remaining = end - now;
  if (remaining <= timeout) {
    sleep_(remaining);
    return true;
  }
  sleep_(timeout);
  return false;
}

void FakeStage::Stop() noexcept {
  ++stops_;
  if (!stopped_ && !faulted_) {
    stopped_at_deg_ = ProfileAt(clock_.Now());
    stopped_ = true;
  }
}

double FakeStage::PositionDeg() { return ProfileAt(clock_.Now()); }

bool FakeStage::moving() { return !stopped_ && !faulted_ && clock_.Now() < start_ + duration_; }

}  // namespace ngarig::acq
