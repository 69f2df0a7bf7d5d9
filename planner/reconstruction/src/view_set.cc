#include <algorithm>
#include <cmath>
#include <Eigen/Eigenvalues>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <spdlog/spdlog.h>

#include "ngarig/planner/reconstruction.h"
#include "parallel.h"
#include "view_set_impl.h"

namespace ngarig::planner {

MaskCounts MaskCounts::Of(const cv::Mat& image) {
  MaskCounts c;
  c.box = cv::boundingRect(image);
  const cv::Mat mask = image(c.box);
  cv::Mat& sum = c.sum;
  sum = cv::Mat(mask.rows + 1, mask.cols + 1, CV_32S, cv::Scalar(0));
  for (int y = 0; y < mask.rows; ++y) {
    const uint8_t* m = mask.ptr<uint8_t>(y);
    const int* above = sum.ptr<int>(y);
    int* row = sum.ptr<int>(y + 1);
    int run = 0;
    for (int x = 0; x < mask.cols; ++x) {
      run += m[x] != 0;
      row[x + 1] = above[x + 1] + run;
    }
  }
  return c;
}

namespace {

// The masks' derived images: pixel count, the colour test's pixels, the pixel counts.
void PrepareMasks(PreparedView& p) {
  p.mask_pixels = static_cast<std::size_t>(cv::countNonZero(p.mask));
  cv::erode(p.mask, p.colour_mask, cv::getStructuringElement(cv::MORPH_CROSS, cv::Size(3, 3)));
  p.mask_sum = MaskCounts::Of(p.mask);
}

// A mask of the view's original image geometry (CV_8UC1, 255 = object) in the undistorted one.
cv::Mat UndistortMask(const PreparedView& p, const cv::Mat& mask) {
  if (p.map1.empty()) return mask.clone();
  cv::Mat mk;
  cv::remap(mask, mk, p.map1, p.map2, cv::INTER_LINEAR, cv::BORDER_CONSTANT, cv::Scalar(0));
  return (mk >= 128) & p.valid;
}

}  // namespace

ViewSet::ViewSet(const std::vector<CalibratedView>& views, const std::vector<cv::Mat>& masks, int threads)
    : impl_(std::make_unique<Impl>()) {
  if (views.empty()) throw InputError("reconstruction: no views given");
  if (masks.size() != views.size())
    throw InputError("reconstruction: " + std::to_string(masks.size()) + " masks for " + std::to_string(views.size()) +
                     " views");
  for (std::size_t i = 0; i < views.size(); ++i) {
    views[i].Check();
    if (masks[i].size() != views[i].image.size() || masks[i].type() != CV_8UC1)
      throw InputError("view '" + views[i].name + "': its mask must be CV_8UC1 of the image's size");
  }
  impl_->threads = threads;
  impl_->views.resize(views.size());
  // The undistortion maps, once per distinct camera (a turntable scan has one camera for all views):
  // fixed-point maps for remap, and where the undistorted pixel has a source pixel.
  struct Maps {
    calib::CameraIntrinsics camera;
    cv::Mat m1, m2;  // CV_16SC2 + CV_16UC1 (cv::convertMaps)
    cv::Mat valid;   // CV_8UC1
    MaskCounts valid_sum;  // its pixel counts
  };
  auto distorted = [](const calib::CameraIntrinsics& c) {
    return c.k1 != 0 || c.k2 != 0 || c.p1 != 0 || c.p2 != 0 || c.k3 != 0;
  };
  auto same = [](const calib::CameraIntrinsics& a, const calib::CameraIntrinsics& b) {
    return a.width_px == b.width_px && a.height_px == b.height_px && a.fx_px == b.fx_px && a.fy_px == b.fy_px &&
           a.cx_px == b.cx_px && a.cy_px == b.cy_px && a.k1 == b.k1 && a.k2 == b.k2 && a.p1 == b.p1 && a.p2 == b.p2 &&
           a.k3 == b.k3;
  };
  std::vector<Maps> maps;
  std::vector<int> map_of(views.size(), -1);
  for (std::size_t i = 0; i < views.size(); ++i) {
    const auto& c = views[i].camera;
    if (!distorted(c)) continue;
    for (std::size_t m = 0; m < maps.size() && map_of[i] < 0; ++m)
      if (same(maps[m].camera, c)) map_of[i] = static_cast<int>(m);
    if (map_of[i] >= 0) continue;
    Maps m;
    m.camera = c;
    const cv::Matx33d K(c.fx_px, 0, c.cx_px, 0, c.fy_px, c.cy_px, 0, 0, 1);
    const cv::Mat D = (cv::Mat_<double>(1, 5) << c.k1, c.k2, c.p1, c.p2, c.k3);
    cv::Mat mx, my;
    const cv::Size size(c.width_px, c.height_px);
    cv::initUndistortRectifyMap(K, D, cv::Mat(), K, size, CV_32FC1, mx, my);
    m.valid = cv::Mat(size, CV_8UC1);
    const float xmax = static_cast<float>(c.width_px) - 0.5f, ymax = static_cast<float>(c.height_px) - 0.5f;
    for (int y = 0; y < size.height; ++y) {
      const float* ax = mx.ptr<float>(y);
      const float* ay = my.ptr<float>(y);
      auto* ok = m.valid.ptr<uint8_t>(y);
      for (int x = 0; x < size.width; ++x)
        ok[x] = (ax[x] >= -0.5f && ax[x] < xmax && ay[x] >= -0.5f && ay[x] < ymax) ? 255 : 0;
    }
    cv::convertMaps(mx, my, m.m1, m.m2, CV_16SC2);
    m.valid_sum = MaskCounts::Of(m.valid);
    map_of[i] = static_cast<int>(maps.size());
    maps.push_back(std::move(m));
  }
  ParallelFor(threads, static_cast<int>(views.size()), [&](int i) {
    const CalibratedView& v = views[static_cast<std::size_t>(i)];
    PreparedView& p = impl_->views[static_cast<std::size_t>(i)];
    p.name = v.name;
    p.w = v.image.cols;
    p.h = v.image.rows;
    p.camera = v.camera;
    p.P = v.PinholeProjection();
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 4; ++c) p.Pf[static_cast<std::size_t>(4 * r + c)] = static_cast<float>(p.P(r, c));
    p.f = 0.5 * (v.camera.fx_px + v.camera.fy_px);
    p.centre = v.table_from_camera.translation();
    p.camera_from_table_R = v.table_from_camera.linear().transpose();
    const cv::Mat mask = masks[static_cast<std::size_t>(i)] > 0;
    if (map_of[static_cast<std::size_t>(i)] < 0) {
      p.image = v.image;
      p.mask = mask;
      p.valid = cv::Mat(v.image.size(), CV_8UC1, cv::Scalar(255));
    } else {
      // Undistort once to the pinhole camera of the same K, so that voxels project with P alone.
      const Maps& m = maps[static_cast<std::size_t>(map_of[static_cast<std::size_t>(i)])];
      cv::remap(v.image, p.image, m.m1, m.m2, cv::INTER_LINEAR, cv::BORDER_CONSTANT, cv::Scalar(0, 0, 0));
      p.map1 = m.m1;
      p.map2 = m.m2;
      p.valid = m.valid;
      p.mask = UndistortMask(p, mask);
    }
    PrepareMasks(p);
    p.valid_sum = map_of[static_cast<std::size_t>(i)] < 0 ? MaskCounts::Of(p.valid)
                                                          : maps[static_cast<std::size_t>(map_of[static_cast<std::size_t>(i)])].valid_sum;
    p.used = p.mask_pixels > 0;
  });
  for (const auto& p : impl_->views)
    if (!p.used)
      spdlog::warn("view '{}': its silhouette is empty; it takes no part in the visual hull (it sees nothing, or "
                   "segmentation failed there)",
                   p.name);
}

ViewSet::~ViewSet() = default;

void ViewSet::SetMasks(const std::vector<cv::Mat>& masks) {
  if (masks.size() != impl_->views.size()) throw InputError("ViewSet::SetMasks: one mask per view");
  ParallelFor(impl_->threads, static_cast<int>(masks.size()), [&](int i) {
    PreparedView& p = impl_->views[static_cast<std::size_t>(i)];
    p.mask = (masks[static_cast<std::size_t>(i)] > 0) & p.valid;
    PrepareMasks(p);
  });
}

cv::Mat ViewSet::Undistorted(int view, const cv::Mat& mask) const {
  return UndistortMask(impl_->views.at(static_cast<std::size_t>(view)), mask > 0);
}

void ViewSet::SetMask(int view, const cv::Mat& mask) {
  PreparedView& p = impl_->views.at(static_cast<std::size_t>(view));
  p.mask = (mask > 0) & p.valid;
  PrepareMasks(p);
}

int ViewSet::size() const { return static_cast<int>(impl_->views.size()); }
bool ViewSet::UsedForHull(int view) const { return impl_->views.at(static_cast<std::size_t>(view)).used; }
const cv::Mat& ViewSet::UndistortedImage(int view) const { return impl_->views.at(static_cast<std::size_t>(view)).image; }
const cv::Mat& ViewSet::UndistortedMask(int view) const { return impl_->views.at(static_cast<std::size_t>(view)).mask; }

std::optional<Eigen::Vector3d> PointNearestAxes(const std::vector<Eigen::Vector3d>& centres,
                                                const std::vector<Eigen::Vector3d>& axes) {
  if (axes.empty()) return std::nullopt;
  Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  for (std::size_t k = 0; k < axes.size(); ++k) {
    const Eigen::Matrix3d Q = Eigen::Matrix3d::Identity() - axes[k] * axes[k].transpose();
    A += Q;
    b += Q * centres[k];
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(A);
  if (eig.eigenvalues()(0) < 1e-3 * std::max(1.0, eig.eigenvalues()(2))) return std::nullopt;
  return Eigen::Vector3d(A.ldlt().solve(b));
}

Eigen::AlignedBox3d ViewSet::AutomaticRegion(bool ground_plane, double ground_z) const {
  // The point nearest every optical axis (least squares), then a cube about it as large as the
  // typical view's frustum allows.
  std::vector<Eigen::Vector3d> axes, centres;
  for (const auto& v : impl_->views) {
    if (!v.used) continue;
    // The optical axis: the camera's z axis in the table frame, the third row of camera_from_table.
    axes.push_back(v.camera_from_table_R.row(2).transpose().normalized());
    centres.push_back(v.centre);
  }
  if (axes.empty()) throw ReconstructionError("every silhouette is empty: no view sees the object");
  Eigen::Vector3d p;
  if (const auto q = PointNearestAxes(centres, axes)) {
    p = *q;
  } else {
    // Axes (nearly) parallel: half a metre in front of the first camera.
    p = centres.front() + 0.5 * axes.front();
  }
  std::vector<double> radii;
  double nearest = 1e30;
  for (std::size_t i = 0; i < impl_->views.size(); ++i) {
    const auto& v = impl_->views[i];
    if (!v.used) continue;
    const Eigen::Vector3d q = v.camera_from_table_R * (p - v.centre);  // p in the camera frame
    nearest = std::min(nearest, q.norm());
    if (q.z() <= 0) continue;
    const double l = (-0.5 - v.camera.cx_px) / v.camera.fx_px, r = (v.w - 0.5 - v.camera.cx_px) / v.camera.fx_px;
    const double t = (-0.5 - v.camera.cy_px) / v.camera.fy_px, bo = (v.h - 0.5 - v.camera.cy_px) / v.camera.fy_px;
    const double d = std::min({(q.x() - l * q.z()) / std::hypot(1.0, l), (r * q.z() - q.x()) / std::hypot(1.0, r),
                               (q.y() - t * q.z()) / std::hypot(1.0, t), (bo * q.z() - q.y()) / std::hypot(1.0, bo)});
    if (d > 0) radii.push_back(d);
  }
  double R = 0.5 * nearest;
  if (!radii.empty()) {
    std::nth_element(radii.begin(), radii.begin() + static_cast<long>(radii.size() / 2), radii.end());
    R = std::min(1.2 * radii[radii.size() / 2], 0.8 * nearest);
  }
  Eigen::AlignedBox3d box(p - Eigen::Vector3d::Constant(R), p + Eigen::Vector3d::Constant(R));
  if (ground_plane) {
    box.min().z() = std::max(box.min().z(), ground_z);
    if (box.max().z() <= ground_z + 1e-3)
      throw ReconstructionError("the cameras look at a point below the turntable plate (z = " + std::to_string(p.z()) +
                                " m): wrong table_from_camera (inverted pose?), or reconstruct with ground_plane off");
  }
  return box;
}

}  // namespace ngarig::planner
