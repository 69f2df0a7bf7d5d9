#pragma once
#include <optional>
// ViewSet's insides, shared by the hull, the colouring and the pipeline (not a public header).
#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cmath>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "ngarig/calib/camera.h"
#include "ngarig/planner/reconstruction.h"

namespace ngarig::planner {

// Counts of a CV_8UC1 mask's nonzero pixels over pixel rectangles: the integral image of the mask's
// bounding box only (the mask is zero outside it; an object covers a part of a large image).
struct MaskCounts {
  cv::Rect box;  // the nonzero pixels' bounding box (empty: none)
  cv::Mat sum;   // CV_32S, (box.height + 1) x (box.width + 1)

  static MaskCounts Of(const cv::Mat& mask);
  // The count over the inclusive rectangle [c0, c1] x [r0, r1] (image coordinates, any values).
  int Count(int c0, int r0, int c1, int r1) const {
    c0 = std::max(c0, box.x);
    r0 = std::max(r0, box.y);
    c1 = std::min(c1, box.x + box.width - 1);
    r1 = std::min(r1, box.y + box.height - 1);
    if (c0 > c1 || r0 > r1) return 0;
    c0 -= box.x;
    c1 -= box.x;
    r0 -= box.y;
    r1 -= box.y;
    return sum.at<int>(r1 + 1, c1 + 1) - sum.at<int>(r0, c1 + 1) - sum.at<int>(r1 + 1, c0) + sum.at<int>(r0, c0);
  }
};

struct PreparedView {
  std::string name;
  int w = 0, h = 0;
  Eigen::Matrix<double, 3, 4> P;   // pinhole projection of the undistorted images
  std::array<float, 12> Pf{};      // the same, row-major floats
  double f = 0;                    // mean focal length, pixels
  Eigen::Vector3d centre;          // camera centre, table frame
  Eigen::Matrix3d camera_from_table_R;  // rotation of camera_from_table
  calib::CameraIntrinsics camera;  // the original camera (with distortion)
  cv::Mat image;                   // undistorted, CV_8UC3
  cv::Mat mask;                    // undistorted, CV_8UC1, 255 = object (0 where invalid)
  cv::Mat valid;                   // CV_8UC1, 255 where the undistorted pixel has a source pixel
  cv::Mat map1, map2;              // the undistortion's remap maps (shared by views of one camera;
                                   // empty for a camera without distortion)
  cv::Mat colour_mask;             // the mask eroded by one pixel: the pixels the colour test may use
                                   // (silhouette-edge pixels mix in the background) and the ones the
                                   // silhouette rule keeps covered (SilhouetteRays)
  MaskCounts mask_sum, valid_sum;  // pixel counts of mask and valid over rectangles
  bool used = true;                // takes part in the hull
  std::size_t mask_pixels = 0;

  // Homogeneous projection of a table point with the float matrix.
  void Project(float x, float y, float z, float& hu, float& hv, float& hw) const {
    const float* p = Pf.data();
    hu = p[0] * x + p[1] * y + p[2] * z + p[3];
    hv = p[4] * x + p[5] * y + p[6] * z + p[7];
    hw = p[8] * x + p[9] * y + p[10] * z + p[11];
  }
};

struct ViewSet::Impl {
  std::vector<PreparedView> views;
  int threads = 0;
};

// The pixel a point projects to (OpenCV convention: pixel i covers [i - 0.5, i + 0.5)).
inline int PixelIndex(float u) { return static_cast<int>(std::floor(u + 0.5f)); }

// The point nearest every optical axis (least squares) of cameras at `centres` looking along `axes`
// (unit vectors, the table frame), or std::nullopt when the axes are (nearly) parallel.
std::optional<Eigen::Vector3d> PointNearestAxes(const std::vector<Eigen::Vector3d>& centres,
                                                const std::vector<Eigen::Vector3d>& axes);

}  // namespace ngarig::planner
