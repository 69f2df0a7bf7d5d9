#pragma once
// The reconstruction's input: calibrated views. Each view is an 8-bit BGR image with its camera
// (calib::CameraIntrinsics, OpenCV distortion and pixel convention) and its pose table_from_camera
// (x_in_table = R * x_in_camera + t, metres). For imported data sets without a turntable (Middlebury)
// the "table" frame is the data set's world frame: table_from_camera = world_from_camera.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "ngarig/calib/camera.h"

namespace ngarig::planner {

struct CalibratedView {
  std::string name;    // used in messages and file names, e.g. "view_000" or "dinoSR0001"
  std::string source;  // where the image came from (informational), e.g. its file
  cv::Mat image;     // 8-bit BGR (CV_8UC3), camera.width_px x camera.height_px
  calib::CameraIntrinsics camera;
  Eigen::Isometry3d table_from_camera = Eigen::Isometry3d::Identity();
  // Optional: the empty turntable seen from the same pose (8-bit BGR, the image's size). Used by
  // SilhouetteMethod::kBackground.
  cv::Mat background;
  // Optional: a silhouette already made (CV_8UC1, 255 = object, 0 = background). Used by kGiven.
  cv::Mat mask;

  // Throws InputError naming the view and what is wrong (image type/size, camera, pose).
  void Check() const;
  // The 3x4 projection of the distortion-free camera: pixel ~ K [R | t] x_table, where [R | t] is
  // camera_from_table. (Distortion is handled by undistorting the images once.)
  Eigen::Matrix<double, 3, 4> PinholeProjection() const;
};

// camera_from_world given as x_cam = R x_world + t (Middlebury, OpenCV's solvePnP) -> world_from_camera.
Eigen::Isometry3d FromCameraFromWorld(const Eigen::Matrix3d& R, const Eigen::Vector3d& t);

}  // namespace ngarig::planner
