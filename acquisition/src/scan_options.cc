#include "ngarig/acquisition/scan_options.h"

#include <cmath>

namespace ngarig::acq {

const char* HomingName(Homing h) { return h == Homing::kHome ? "home" : "current"; }

Homing ParseHoming(const std::string& s) {
  if (s == "home") return Homing::kHome;
  if (s == "current") return Homing::kCurrentIsZero;
  throw InputError("homing must be 'home' (run the drive's homing) or 'current' (take the current position as 0), got '" +
                   s + "'");
}

void ScanOptions::Check() const {
  auto bad = [](const std::string& what) { throw InputError("scan options: " + what); };
  if (steps < 1 || steps > 3600) bad("steps must be in 1..3600, got " + std::to_string(steps));
  if (!(step_deg > 0) || step_deg > 360) bad("step_deg must be in (0, 360], got " + std::to_string(step_deg));
  if (steps * step_deg > 360.0 + 1e-9)
    bad("steps x step_deg = " + std::to_string(steps * step_deg) + " deg exceeds one revolution");
  if (!(extra_settle_ms >= 0) || extra_settle_ms > 60000) bad("extra_settle_ms must be in 0..60000");
  if (flush_frames < 0 || flush_frames > 100) bad("flush_frames must be in 0..100");
  if (capture_retries < 0 || capture_retries > 100) bad("capture_retries must be in 0..100");
  if (!(move_timeout_s > 0) || move_timeout_s > 3600) bad("move_timeout_s must be in (0, 3600]");
  if (out_dir.empty()) bad("out_dir (the session folder, --out) is required");
  if (!(position_tolerance_deg > 0) || position_tolerance_deg > 10)
    bad("position_tolerance_deg must be in (0, 10], got " + std::to_string(position_tolerance_deg));
  if (!(poll_interval_ms > 0) || poll_interval_ms > 1000)
    bad("poll_interval_ms must be in (0, 1000], got " + std::to_string(poll_interval_ms));
  checks.Check();
}

}  // namespace ngarig::acq
