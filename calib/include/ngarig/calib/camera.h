#pragma once
// Pinhole camera with OpenCV's 5-parameter distortion (k1 k2 p1 p2 k3).
// Pixel convention (docs/conventions.md): OpenCV's — pixel (0,0) is the CENTRE of the top-left
// pixel, x to the right, y down; the image spans [-0.5, w-0.5] x [-0.5, h-0.5].
// Camera frame: OpenCV's — x right, y down, z forward (optical axis).
#include "ngarig/util/input_error.h"
#include <Eigen/Core>
#include <optional>
#include <stdexcept>
#include <string>

namespace ngarig::calib {

// Bad input or an invalid parameter (exit code 2 in the CLI).
using InputError = util::InputError;  // ngarig/util/input_error.h: the one InputError

struct CameraIntrinsics {
  int width_px = 640;
  int height_px = 480;
  double fx_px = 600.0;  // focal length in pixels
  double fy_px = 600.0;
  double cx_px = 319.5;  // principal point, OpenCV pixel convention
  double cy_px = 239.5;
  double k1 = 0, k2 = 0, p1 = 0, p2 = 0, k3 = 0;  // OpenCV distortion coefficients

  // Throws InputError naming the field when a value is out of range.
  void Check() const;

  // Normalised image coordinates (x/z, y/z) → distorted normalised coordinates.
  Eigen::Vector2d Distort(const Eigen::Vector2d& xn) const;
  // Inverse of Distort by fixed-point iteration (as cv::undistortPoints), then one Newton polish.
  Eigen::Vector2d Undistort(const Eigen::Vector2d& xd) const;

  // Projects a point in the camera frame (metres) to pixels; nullopt if z <= 0 (behind the camera).
  std::optional<Eigen::Vector2d> Project(const Eigen::Vector3d& x_in_camera) const;
  // The unit ray in the camera frame through a pixel.
  Eigen::Vector3d Unproject(const Eigen::Vector2d& pixel) const;
  // True when the pixel lies on the image (within [-0.5, w-0.5) x [-0.5, h-0.5)).
  bool InImage(const Eigen::Vector2d& pixel) const;
};

}  // namespace ngarig::calib
