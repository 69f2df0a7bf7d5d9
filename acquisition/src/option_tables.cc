#include "ngarig/acquisition/option_tables.h"

namespace ngarig::acq {
namespace {

using util::Field;

std::vector<util::OptionField<ScanOptions>> MakeScanFields() {
  using S = ScanOptions;
  return {
      util::IntegerOption<S>("steps", Field(&S::steps), "views", "views in one revolution, 1..3600"),
      util::NumberOption<S>("step_deg", Field(&S::step_deg), "deg", "turntable step between views, (0, 360], steps x step <= 360"),
      util::NumberOption<S>("extra_settle_ms", Field(&S::extra_settle_ms), "ms", "wait after \"target reached\" before capturing, 0..60000"),
      util::IntegerOption<S>("flush_frames", Field(&S::flush_frames), "frames",
                             "at most this many stale camera frames dropped after each move, 0..100"),
      util::IntegerOption<S>("capture_retries", Field(&S::capture_retries), "", "retries of a frame that fails the checks, 0..100"),
      util::BoolOption<S>("background_pass", Field(&S::background_pass), "scan the empty turntable first (for silhouettes)"),
      util::NumberOption<S>("move_timeout_s", Field(&S::move_timeout_s), "s", "one move must reach its target within this, (0, 3600]"),
      util::NameOption<S>("homing", Field(&S::homing), {"home", "current"}, &HomingName, &ParseHoming,
                          "home (the drive's homing) | current (take the current position as 0)"),
      util::BoolOption<S>("return_to_zero", Field(&S::return_to_zero), "move back to 0 after the last view"),
      util::NumberOption<S>("position_tolerance_deg", Field(&S::position_tolerance_deg), "deg",
                            "|reported - commanded| allowed once settled, (0, 10]"),
      util::NumberOption<S>("poll_interval_ms", Field(&S::poll_interval_ms), "ms", "how often waits look at the cancel flag, (0, 1000]"),
      util::BoolOption<S>("overlap_writes", Field(&S::overlap_writes),
                          "write each view on a writer thread while the table moves to the next"),
  };
}

std::vector<util::OptionField<FrameCheckOptions>> MakeCheckFields() {
  using C = FrameCheckOptions;
  return {
      util::BoolOption<C>("enabled", Field(&C::enabled), "false accepts every frame (the size check stays on)"),
      util::NumberOption<C>("black_mean_max", Field(&C::black_mean_max), "gray", "a gray mean at or below this ..., 0..255"),
      util::NumberOption<C>("black_p99_max", Field(&C::black_p99_max), "gray", "... and a 99th percentile at or below this: black, 0..255"),
      util::NumberOption<C>("saturated_level", Field(&C::saturated_level), "gray", "a pixel at or above this is saturated, 1..255"),
      util::NumberOption<C>("saturated_fraction_max", Field(&C::saturated_fraction_max), "fraction",
                            "more saturated pixels than this: saturated, (0, 1]"),
      util::BoolOption<C>("frozen", Field(&C::frozen), "reject a frame bit-identical to the previous accepted one"),
      util::NumberOption<C>("blur_ratio_min", Field(&C::blur_ratio_min), "",
                            "Laplacian variance below ratio x the session's running median: blurred, 0..1"),
      util::IntegerOption<C>("blur_min_history", Field(&C::blur_min_history), "frames",
                             "accepted frames before the blur check applies, 1..1000"),
  };
}

std::vector<util::OptionField<V4l2CameraOptions>> MakeCameraFields() {
  using V = V4l2CameraOptions;
  return {
      util::TextOption<V>("device", Field(&V::device), "a path or an index; used when neither --camera nor rig.camera_device names one"),
      util::IntegerOption<V>("width_px", Field(&V::width_px), "px", "requested frame width, 16..8192"),
      util::IntegerOption<V>("height_px", Field(&V::height_px), "px", "requested frame height, 16..8192"),
      util::TextOption<V>("fourcc", Field(&V::fourcc), "MJPG | YUYV"),
      util::OptionalNumberOption<V>("exposure", Field(&V::exposure), "100 us", "manual exposure, locked where the device allows; null: auto"),
      util::OptionalNumberOption<V>("gain", Field(&V::gain), "device units", "manual gain; null: left as the device has it"),
      util::OptionalNumberOption<V>("white_balance_k", Field(&V::white_balance_k), "K", "manual white balance, 2000..10000; null: auto"),
      util::IntegerOption<V>("buffer_size", Field(&V::buffer_size), "buffers", "driver buffers requested, 1..32 (fewer: fewer stale frames)"),
      util::IntegerOption<V>("frame_timeout_ms", Field(&V::frame_timeout_ms), "ms",
                             "longest wait for one frame before the camera counts as stalled, 50..60000"),
      util::IntegerOption<V>("flagged_frames_tolerated", Field(&V::flagged_frames_tolerated), "frames",
                             "frames the driver flags corrupt dropped in a row (0: the first stops the scan), 0..100"),
      util::BoolOption<V>("require_locked", Field(&V::require_locked), "true: a setting that does not stick is an error, not a warning"),
  };
}

}  // namespace

const std::vector<util::OptionField<ScanOptions>>& ScanOptionFields() {
  static const auto fields = MakeScanFields();
  return fields;
}
const std::vector<util::OptionField<FrameCheckOptions>>& FrameCheckOptionFields() {
  static const auto fields = MakeCheckFields();
  return fields;
}
const std::vector<util::OptionField<V4l2CameraOptions>>& CameraOptionFields() {
  static const auto fields = MakeCameraFields();
  return fields;
}

}  // namespace ngarig::acq
