#pragma once
// A small rasteriser with OpenCV for pictures and checks: a mesh flat shaded (z-buffer, one light
// at the camera, vertex colours when present), a mesh's silhouette in a calibrated camera
// (distortion included: vertices go through CameraIntrinsics::Project), and masks over frames.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "ngarig/calib/camera.h"
#include "ngarig/planner/mesh.h"

namespace ngarig::planner {

// The pose of a camera at `eye` looking at `target`, image up towards `up` (table frame).
Eigen::Isometry3d LookAt(const Eigen::Vector3d& eye, const Eigen::Vector3d& target,
                         const Eigen::Vector3d& up = Eigen::Vector3d::UnitZ());

// Flat-shaded picture of the mesh (8-bit BGR). Colours: the mesh's vertex colours (linear RGB, shown
// in sRGB) or a light grey. Back faces are drawn darker red-brown so holes and inside-out parts show.
cv::Mat RenderShaded(const TriangleMesh& mesh, const calib::CameraIntrinsics& camera,
                     const Eigen::Isometry3d& table_from_camera, const cv::Scalar& background = cv::Scalar(40, 40, 40));

// Three views around the mesh's bounding box (front, side, from above), side by side, with labels.
cv::Mat RenderThreeViews(const TriangleMesh& mesh, int tile_px = 480, const std::string& title = "");

// CV_8UC1, 255 where the mesh covers the pixel centre.
cv::Mat RenderMask(const TriangleMesh& mesh, const calib::CameraIntrinsics& camera,
                   const Eigen::Isometry3d& table_from_camera);

// The frame with the mask's outline (green) and a tint inside; `other` (optional) outlined in red.
cv::Mat MaskOverlay(const cv::Mat& bgr, const cv::Mat& mask, const cv::Mat& other = cv::Mat());

// Images tiled in a grid `cols` wide, each scaled to `tile_width` pixels.
cv::Mat Montage(const std::vector<cv::Mat>& images, int cols, int tile_width);

}  // namespace ngarig::planner
