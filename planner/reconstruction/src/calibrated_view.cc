#include "ngarig/planner/calibrated_view.h"

#include <cmath>

#include "ngarig/planner/reconstruction_options.h"

namespace ngarig::planner {

void CalibratedView::Check() const {
  const std::string who = "view '" + name + "': ";
  try {
    camera.Check();
  } catch (const std::exception& e) {
    throw InputError(who + "camera: " + e.what());
  }
  if (image.empty()) throw InputError(who + "no image (load the frame before reconstructing)");
  if (image.type() != CV_8UC3)
    throw InputError(who + "the image must be 8-bit BGR (CV_8UC3); convert it with cv::cvtColor");
  if (image.cols != camera.width_px || image.rows != camera.height_px)
    throw InputError(who + "the image is " + std::to_string(image.cols) + "x" + std::to_string(image.rows) +
                     " but the camera is " + std::to_string(camera.width_px) + "x" +
                     std::to_string(camera.height_px) + " (wrong calibration for these frames?)");
  if (!background.empty() && (background.size() != image.size() || background.type() != CV_8UC3))
    throw InputError(who + "the background image must be 8-bit BGR of the image's size");
  if (!mask.empty() && (mask.size() != image.size() || mask.type() != CV_8UC1))
    throw InputError(who + "the mask must be CV_8UC1 of the image's size");
  const Eigen::Matrix3d R = table_from_camera.linear();
  if (!R.allFinite() || !table_from_camera.translation().allFinite())
    throw InputError(who + "table_from_camera is not finite");
  if ((R * R.transpose() - Eigen::Matrix3d::Identity()).norm() > 1e-5 || R.determinant() < 0)
    throw InputError(who + "table_from_camera's rotation is not a rotation (R R^T != I or det < 0)");
}

Eigen::Matrix<double, 3, 4> CalibratedView::PinholeProjection() const {
  Eigen::Matrix3d K;
  K << camera.fx_px, 0, camera.cx_px, 0, camera.fy_px, camera.cy_px, 0, 0, 1;
  const Eigen::Isometry3d camera_from_table = table_from_camera.inverse();
  Eigen::Matrix<double, 3, 4> Rt;
  Rt.leftCols<3>() = camera_from_table.linear();
  Rt.col(3) = camera_from_table.translation();
  return K * Rt;
}

Eigen::Isometry3d FromCameraFromWorld(const Eigen::Matrix3d& R, const Eigen::Vector3d& t) {
  Eigen::Isometry3d camera_from_world = Eigen::Isometry3d::Identity();
  camera_from_world.linear() = R;
  camera_from_world.translation() = t;
  return camera_from_world.inverse();
}

}  // namespace ngarig::planner
