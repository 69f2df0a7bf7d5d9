#include "ngarig/calib/option_table.h"

#include "ngarig/calib/board.h"

namespace ngarig::calib {
namespace {

using util::Field;
using D = DetectorOptions;
using C = CalibrationOptions;

std::string FamilyName(TagFamily f) { return FamilyInfo(f).name; }

std::vector<DetectorOptionField> MakeDetectorFields() {
  std::vector<std::string> families;
  for (TagFamily f : AllTagFamilies()) families.push_back(FamilyName(f));
  return {
      util::NameOption<D>("detector_family", Field(&D::family), families, &FamilyName, &TagFamilyFromName,
                          "tag family without a layout (a layout names its own)"),
      util::NumberOption<D>("detector_decimation", Field(&D::decimation), "",
                            "apriltag quad_decimate: quad search on an image this many times smaller, 1..8"),
      util::NumberOption<D>("detector_sigma_px", Field(&D::sigma_px), "px", "apriltag quad_sigma: blur before the quad search, 0..5"),
      util::IntegerOption<D>("detector_threads", Field(&D::threads), "threads", "apriltag worker threads per detector, 1..64"),
      util::BoolOption<D>("detector_refine_edges", Field(&D::refine_edges), "apriltag refine_edges (acts when decimation > 1)"),
      util::NumberOption<D>("detector_decode_sharpening", Field(&D::decode_sharpening), "", "apriltag decode_sharpening, 0..1"),
      util::IntegerOption<D>("detector_max_hamming", Field(&D::max_hamming), "bits", "bit errors corrected when decoding, 0..2"),
      util::NameOption<D>("detector_image", Field(&D::image), {"both", "linearised", "raw"}, &DetectImageName,
                          &DetectImageFromName, "which image apriltag decodes: both (merged by id), linearised, raw"),
      util::BoolOption<D>("detector_refit_edges", Field(&D::refit_edges), "refit every tag's edges as straight lines (false: apriltag's corners)"),
      util::NumberOption<D>("detector_max_variant_difference_px", Field(&D::max_variant_difference_px), "px",
                            "image both: a tag whose two decodings differ by more is rejected, 0.1..50"),
      util::BoolOption<D>("detector_subpix", Field(&D::subpix), "cv::cornerSubPix on the corners (off: worse on the sim's truth)"),
      util::IntegerOption<D>("detector_subpix_window_px", Field(&D::subpix_window_px), "px", "cornerSubPix half window, 1..10"),
  };
}

std::vector<CalibrationOptionField> MakeCalibrationFields() {
  return {
      util::BoolOption<C>("fix_aspect", Field(&C::fix_aspect), "fx = fy"),
      util::BoolOption<C>("fix_k3", Field(&C::fix_k3), "k3 = 0 (free it for wide lenses whose boards reach the corners)"),
      util::BoolOption<C>("fix_tangential", Field(&C::fix_tangential), "p1 = p2 = 0"),
      util::NumberOption<C>("huber_px", Field(&C::huber_px), "px", "Huber loss scale on each corner's residual (0: least squares), 0..100"),
      util::IntegerOption<C>("max_iterations", Field(&C::max_iterations), "iterations", "of the joint refinement, 1..10000"),
      util::NumberOption<C>("max_view_angle_deg", Field(&C::max_view_angle_deg), "deg",
                            "tags seen more obliquely are left out of the refinement, 10..90"),
      util::NumberOption<C>("outlier_px", Field(&C::outlier_px), "px",
                            "a tag with a corner farther than max(this, 5 x RMS) is dropped and the solve re-run (0: keep all), 0..100"),
      util::IntegerOption<C>("min_views", Field(&C::min_views), "views", "fewer usable views is an error, 1..1000"),
      util::IntegerOption<C>("min_tags_per_view", Field(&C::min_tags_per_view), "tags", "a view with fewer usable tags is left out, 1..1000"),
      util::NumberOption<C>("missed_step_deg", Field(&C::missed_step_deg), "deg", "a step off the commanded one by more is flagged"),
      util::BoolOption<C>("cross_validate", Field(&C::cross_validate), "also calibrate the even and the odd views alone and compare"),
      util::BoolOption<C>("refit_with_camera", Field(&C::refit_with_camera),
                          "refit the tags' edges through the first pass's distortion and solve again"),
      util::BoolOption<C>("signed_edges_on_jpeg", Field(&C::signed_edges_on_jpeg),
                          "the refit counts a JPEG frame's edge gradient with its sign (docs/calibration.md)"),
      util::NumberOption<C>("warn_saturated_fraction", Field(&C::warn_saturated_fraction), "fraction",
                            "warn when more of a frame's pixels are saturated, 0..1"),
      util::NumberOption<C>("max_saturated_tag_fraction", Field(&C::max_saturated_tag_fraction), "fraction",
                            "a tag with more of its box saturated is rejected, 0..1"),
      util::NumberOption<C>("warn_sharpness_fraction", Field(&C::warn_sharpness_fraction), "fraction",
                            "warn when a frame's steepest edges are less steep than this part of the median frame's, 0..1"),
      util::BoolOption<C>("refine_boards", Field(&C::refine_boards), "always solve the boards' poses on the plate"),
      util::BoolOption<C>("check_boards", Field(&C::check_boards), "solve them once to check the layout's poses (and use them when off)"),
      util::IntegerOption<C>("refine_boards_min_views", Field(&C::refine_boards_min_views), "views",
                             "boards seen in fewer views stay at their layout pose, 1..1000"),
      util::NumberOption<C>("board_shift_mm", Field(&C::board_shift_mm), "mm", "a board found farther from its layout pose is off"),
      util::NumberOption<C>("board_rotation_deg", Field(&C::board_rotation_deg), "deg", "... or turned more"),
      util::NumberOption<C>("moved_camera_mm", Field(&C::moved_camera_mm), "mm",
                            "the two passes' cameras farther apart: the background pass is left out"),
      util::NumberOption<C>("moved_camera_deg", Field(&C::moved_camera_deg), "deg", "... or turned more"),
      util::IntegerOption<C>("threads", Field(&C::threads), "threads", "tag detection and cross-validation threads (0: one per core), 0..64"),
      util::NumberOption<C>("warn_sigma_f_rel", Field(&C::warn_sigma_f_rel), "fraction",
                            "warn (degenerate geometry) when fx's standard deviation exceeds this part of fx"),
      util::NumberOption<C>("warn_sigma_c_px", Field(&C::warn_sigma_c_px), "px", "... or cx's or cy's exceeds this"),
  };
}

}  // namespace

const std::vector<DetectorOptionField>& DetectorOptionFields() {
  static const std::vector<DetectorOptionField> k = MakeDetectorFields();
  return k;
}

const std::vector<CalibrationOptionField>& CalibrationOptionFields() {
  static const std::vector<CalibrationOptionField> k = MakeCalibrationFields();
  return k;
}

bool SetCalibrationKey(DetectorOptions& detector, CalibrationOptions& calibration, const std::string& key,
                       const std::string& value) {
  if (util::FindOption(DetectorOptionFields(), key)) {
    util::SetOption(DetectorOptionFields(), detector, key, value, "detector options");
    return true;
  }
  if (util::FindOption(CalibrationOptionFields(), key)) {
    util::SetOption(CalibrationOptionFields(), calibration, key, value, "calibration options");
    return true;
  }
  return false;
}

std::string CalibrationKeys() {
  return util::OptionKeys(CalibrationOptionFields()) + ", " + util::OptionKeys(DetectorOptionFields());
}

}  // namespace ngarig::calib
