#pragma once
// What a calibration writes (docs/calibration.md): camera.yaml (OpenCV FileStorage with the keys OpenCV's
// calibration sample writes), camera_info.yaml (ROS camera_info), calibration.json, and pictures.
#include <filesystem>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "ngarig/calib/calibrate.h"
#include "ngarig/calib/calibrate_frames.h"

namespace ngarig::calib {

// OpenCV FileStorage YAML: calibration_time, nframes, image_width, image_height, flags, camera_matrix,
// distortion_coefficients (1 x 5: k1 k2 p1 p2 k3), avg_reprojection_error, per_view_reprojection_errors.
void WriteOpenCvCameraYaml(const std::filesystem::path& path, const CameraIntrinsics& camera, double rms_px,
                           const std::vector<double>& per_view_rms_px, bool fix_aspect);
// ROS camera_info YAML (camera_calibration_parsers' layout, distortion_model plumb_bob).
void WriteRosCameraInfo(const std::filesystem::path& path, const CameraIntrinsics& camera,
                        const std::string& camera_name = "ngarig");
// Reads camera.yaml back (camera_matrix, distortion_coefficients, image_width/height). Throws InputError.
CameraIntrinsics ReadOpenCvCameraYaml(const std::filesystem::path& path);

// calibration.json: intrinsics with their sigmas, RMS, the axis, world_from_camera, every view's angle
// (estimated vs commanded, sigma, missed-step flag), table_from_camera and position sigma, warnings.
std::string TurntableCalibrationJson(const TurntableCalibration& c);
std::string IntrinsicsCalibrationJson(const IntrinsicsCalibration& c);

// detections.json (format "ngarig-detections", version 1; docs/calibration.md, docs/detections.schema.json):
// per view every tag found (id, corners in OpenCV's pixel convention, decision margin, Hamming distance,
// which image decoded it, board) and whether it was used, or rejected and why.
//  - a turntable calibration: `frames[k]` / `files[k]` / r.detections[k] / r.calibration.views[k] belong
//    together; a tag is used when the layout's filter kept it, its view was used and the refinement did
//    not leave it out.
std::string TurntableDetectionsJson(const FramesCalibration& r, const std::vector<TurntableFrame>& frames,
                                    const std::vector<std::string>& files, const BoardLayout& layout,
                                    const std::string& layout_source, const DetectorOptions& detector);
//  - photographs (`ngarig calibrate detect`): every detection; with a layout, each tag's verdict from
//    FilterForLayout (`frames[k]`), without one every tag is "found" (repeated ids allowed).
struct PhotoDetections {
  std::string file;
  int width_px = 0, height_px = 0;
  std::vector<TagDetection> found;  // the detector's output
  std::optional<FrameTags> filtered;  // with a layout
};
std::string PhotoDetectionsJson(const std::vector<PhotoDetections>& photos, const BoardLayout* layout,
                                const std::string& layout_source, const DetectorOptions& detector);
// The frame with every detection outlined: green used/kept, red rejected, yellow found (no layout), with
// its id, and corner 0 marked.
cv::Mat DrawDetections(const cv::Mat& frame, const std::vector<TagVerdict>& verdicts, const std::string& caption);

// The frame with the detected corners (green circles) and the reprojected model corners (red crosses),
// residuals drawn 10x (yellow), and the view's RMS in the corner.
cv::Mat DrawReprojection(const cv::Mat& frame, const ViewResiduals& r, const std::string& caption);
// Per-view RMS and max error (bars), and the angle error when given (turntable views).
cv::Mat DrawErrorPlot(const std::vector<std::string>& labels, const std::vector<double>& rms_px,
                      const std::vector<double>& max_px, const std::vector<double>& angle_error_deg = {});
// The camera ring seen from above the table: the plate, the boards, each view's camera centre and
// viewing direction, in the table frame.
cv::Mat DrawCameraRing(const TurntableCalibration& c, const BoardLayout& layout);

}  // namespace ngarig::calib
