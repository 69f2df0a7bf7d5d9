// Turntable and hand-held calibration: initialisation with OpenCV, joint refinement with Ceres.
#include "ngarig/calib/calibrate.h"
#include "ngarig/util/units.h"

#include <optional>
#include <tbb/task_group.h>
#include <thread>
#include <ceres/ceres.h>
#include <ceres/rotation.h>
#include <spdlog/spdlog.h>

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <map>
#include <set>
#include <numbers>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>

namespace ngarig::calib {

void CalibrationOptions::Check() const {
  auto bad = [](const std::string& f, const std::string& range) {
    throw InputError("CalibrationOptions." + f + " must be " + range);
  };
  if (!(huber_px >= 0 && huber_px <= 100)) bad("huber_px", "in 0..100 px");
  if (max_iterations < 1 || max_iterations > 10000) bad("max_iterations", "in 1..10000");
  if (!(max_view_angle_deg >= 10 && max_view_angle_deg <= 90)) bad("max_view_angle_deg", "in 10..90 deg");
  if (!(outlier_px >= 0 && outlier_px <= 100)) bad("outlier_px", "in 0..100 px");
  if (min_views < 1 || min_views > 1000) bad("min_views", "in 1..1000");
  if (min_tags_per_view < 1 || min_tags_per_view > 1000) bad("min_tags_per_view", "in 1..1000");
  if (!(missed_step_deg > 0 && missed_step_deg < 90)) bad("missed_step_deg", "in (0, 90) deg");
  if (!(warn_sigma_f_rel > 0)) bad("warn_sigma_f_rel", "> 0");
  if (!(warn_sigma_c_px > 0)) bad("warn_sigma_c_px", "> 0 px");
  if (threads < 0 || threads > 64) bad("threads", "in 0..64 (0: one per core)");
  if (refine_boards_min_views < 1 || refine_boards_min_views > 1000) bad("refine_boards_min_views", "in 1..1000");
  if (!(board_shift_mm > 0)) bad("board_shift_mm", "> 0 mm");
  if (!(board_rotation_deg > 0)) bad("board_rotation_deg", "> 0 deg");
  if (!(moved_camera_mm > 0)) bad("moved_camera_mm", "> 0 mm");
  if (!(warn_saturated_fraction >= 0 && warn_saturated_fraction <= 1)) bad("warn_saturated_fraction", "in 0..1");
  if (!(warn_sharpness_fraction >= 0 && warn_sharpness_fraction <= 1)) bad("warn_sharpness_fraction", "in 0..1");
  if (!(max_saturated_tag_fraction >= 0 && max_saturated_tag_fraction <= 1)) bad("max_saturated_tag_fraction", "in 0..1");
  if (!(moved_camera_deg > 0)) bad("moved_camera_deg", "> 0 deg");
}

namespace {

// "view 3", or "background view 3" for the background pass.
std::string ViewName(const TurntableViewResult& r) {
  return fmt::format("{}view {}", r.background ? "background " : "", r.index);
}

constexpr double kDeg = util::kRadPerDeg;  // ngarig/util/units.h

// intr = fx fy cx cy k1 k2 p1 p2 k3
template <typename T>
void ProjectT(const T* intr, const T* X, bool same_f, T* uv) {
  const T x = X[0] / X[2], y = X[1] / X[2];
  const T r2 = x * x + y * y;
  const T radial = T(1) + r2 * (intr[4] + r2 * (intr[5] + r2 * intr[8]));
  const T xd = x * radial + T(2) * intr[6] * x * y + intr[7] * (r2 + T(2) * x * x);
  const T yd = y * radial + intr[6] * (r2 + T(2) * y * y) + T(2) * intr[7] * x * y;
  const T fy = same_f ? intr[0] : intr[1];
  uv[0] = intr[0] * xd + intr[2];
  uv[1] = fy * yd + intr[3];
}

// The reprojection error of point X through a 6-vector pose (angle-axis, translation) and the
// intrinsics: the tail every residual here shares.
template <typename T>
void PoseReprojection(const T* intr, const T* pose, const T* X, const Eigen::Vector2d& px, bool same_f, T* res) {
  T xc[3];
  ceres::AngleAxisRotatePoint(pose, X, xc);
  xc[0] += pose[3];
  xc[1] += pose[4];
  xc[2] += pose[5];
  T uv[2];
  ProjectT(intr, xc, same_f, uv);
  res[0] = uv[0] - T(px.x());
  res[1] = uv[1] - T(px.y());
}

// A point of the turntable's frame at angle 0 (x0) seen in a view: undo the axis' tilt and offset
// (ax), turn by the view's angle (ang), into the camera (cw: angle-axis, translation), project, and the
// residual against the detected pixel.
template <typename T>
void TurntableReprojection(const T* x0, const T* intr, const T* cw, const T* ax, const T* ang,
                           const Eigen::Vector2d& px, bool same_f, T* res) {
  // Delta = (R(rx, ry, 0), (tx, ty, 0)); Delta^-1 X = R^T (X - t)
  const T d[3] = {x0[0] - ax[2], x0[1] - ax[3], x0[2]};
  const T minus_r[3] = {-ax[0], -ax[1], T(0)};
  T xt[3];
  ceres::AngleAxisRotatePoint(minus_r, d, xt);
  const T c = cos(ang[0]), s = sin(ang[0]);
  const T xw[3] = {c * xt[0] - s * xt[1], s * xt[0] + c * xt[1], xt[2]};
  PoseReprojection(intr, cw, xw, px, same_f, res);
}

// A corner of a turntable view: camera_from_world * Rz(angle) * Delta^-1 * X_table0.
struct TurntableResidual {
  Eigen::Vector3d X;  // table0 frame
  Eigen::Vector2d px;
  bool same_f;
  template <typename T>
  bool operator()(const T* intr, const T* cw, const T* ax, const T* ang, T* res) const {
    const T x0[3] = {T(X.x()), T(X.y()), T(X.z())};
    TurntableReprojection(x0, intr, cw, ax, ang, px, same_f, res);
    return true;
  }
};

// The same with the corner's board moved by a correction (angle-axis about the board's centre, then a
// translation; layout frame): X_layout' = R_b (X_layout - c_b) + c_b + t_b, then table0_from_layout.
struct TurntableBoardResidual {
  Eigen::Vector3d X_rel;   // X_layout - c_b
  Eigen::Vector3d centre;  // c_b
  Eigen::Matrix3d R0;      // table0_from_layout
  Eigen::Vector3d t0;
  Eigen::Vector2d px;
  bool same_f;
  template <typename T>
  bool operator()(const T* intr, const T* cw, const T* ax, const T* ang, const T* board, T* res) const {
    const T xr[3] = {T(X_rel.x()), T(X_rel.y()), T(X_rel.z())};
    T xb[3];
    ceres::AngleAxisRotatePoint(board, xr, xb);
    const T xl[3] = {xb[0] + T(centre.x()) + board[3], xb[1] + T(centre.y()) + board[4], xb[2] + T(centre.z()) + board[5]};
    T x0[3];
    for (int r = 0; r < 3; ++r) x0[r] = T(R0(r, 0)) * xl[0] + T(R0(r, 1)) * xl[1] + T(R0(r, 2)) * xl[2] + T(t0(r));
    TurntableReprojection(x0, intr, cw, ax, ang, px, same_f, res);
    return true;
  }
};

// A corner of a free-pose view: camera_from_target * X.
struct PoseResidual {
  Eigen::Vector3d X;
  Eigen::Vector2d px;
  bool same_f;
  template <typename T>
  bool operator()(const T* intr, const T* pose, T* res) const {
    const T x[3] = {T(X.x()), T(X.y()), T(X.z())};
    PoseReprojection(intr, pose, x, px, same_f, res);
    return true;
  }
};

std::array<double, 9> ToArray(const CameraIntrinsics& K) { return {K.fx_px, K.fy_px, K.cx_px, K.cy_px, K.k1, K.k2, K.p1, K.p2, K.k3}; }
void FromArray(const std::array<double, 9>& a, bool same_f, CameraIntrinsics& K) {
  K.fx_px = a[0];
  K.fy_px = same_f ? a[0] : a[1];
  K.cx_px = a[2];
  K.cy_px = a[3];
  K.k1 = a[4];
  K.k2 = a[5];
  K.p1 = a[6];
  K.p2 = a[7];
  K.k3 = a[8];
}

void SetIntrinsicsManifold(ceres::Problem& problem, double* intr, const CalibrationOptions& o) {
  std::vector<int> fixed;
  fixed.reserve(4);
  for (int i = 0; i < 9; ++i)
    if ((i == 1 && o.fix_aspect) || ((i == 6 || i == 7) && o.fix_tangential) || (i == 8 && o.fix_k3)) fixed.push_back(i);
  if (!fixed.empty()) problem.SetManifold(intr, new ceres::SubsetManifold(9, fixed));
}

std::array<double, 6> PoseToArray(const Eigen::Isometry3d& T) {
  std::array<double, 6> p{};
  const Eigen::Matrix3d R = T.linear();
  ceres::RotationMatrixToAngleAxis(ceres::ColumnMajorAdapter3x3(R.data()), p.data());
  p[3] = T.translation().x();
  p[4] = T.translation().y();
  p[5] = T.translation().z();
  return p;
}
Eigen::Isometry3d ArrayToPose(const double* p) {
  Eigen::Matrix3d R;
  ceres::AngleAxisToRotationMatrix(p, ceres::ColumnMajorAdapter3x3(R.data()));
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = R;
  T.translation() = Eigen::Vector3d(p[3], p[4], p[5]);
  return T;
}
Eigen::Isometry3d Rz(double a) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(a, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  return T;
}

cv::Mat CameraMatrix(const CameraIntrinsics& K) {
  return (cv::Mat_<double>(3, 3) << K.fx_px, 0, K.cx_px, 0, K.fy_px, K.cy_px, 0, 0, 1);
}
cv::Mat DistCoeffs(const CameraIntrinsics& K) { return (cv::Mat_<double>(1, 5) << K.k1, K.k2, K.p1, K.p2, K.k3); }

// cv::calibrateCamera on planar groups (z = 0): the initial intrinsics.
CameraIntrinsics InitialIntrinsics(int w, int h, const std::vector<std::vector<Correspondence>>& groups,
                                   const CalibrationOptions& o) {
  std::vector<std::vector<cv::Point3f>> obj;
  std::vector<std::vector<cv::Point2f>> img;
  for (const auto& g : groups) {
    std::vector<cv::Point3f> ob;
    std::vector<cv::Point2f> im;
    for (const auto& c : g) {
      ob.emplace_back(static_cast<float>(c.point_m.x()), static_cast<float>(c.point_m.y()), 0.f);
      im.emplace_back(static_cast<float>(c.pixel.x()), static_cast<float>(c.pixel.y()));
    }
    obj.push_back(ob);
    img.push_back(im);
  }
  cv::Mat K = cv::Mat::eye(3, 3, CV_64F), D;
  std::vector<cv::Mat> rv, tv;
  int flags = cv::CALIB_FIX_K3 | cv::CALIB_ZERO_TANGENT_DIST;
  if (o.fix_aspect) flags |= cv::CALIB_FIX_ASPECT_RATIO;
  cv::calibrateCamera(obj, img, cv::Size(w, h), K, D, rv, tv, flags,
                      cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 30, 1e-9));
  CameraIntrinsics c;
  c.width_px = w;
  c.height_px = h;
  c.fx_px = K.at<double>(0, 0);
  c.fy_px = K.at<double>(1, 1);
  c.cx_px = K.at<double>(0, 2);
  c.cy_px = K.at<double>(1, 2);
  c.k1 = D.at<double>(0);
  c.k2 = D.at<double>(1);
  return c;
}

std::optional<Eigen::Isometry3d> SolvePose(const std::vector<Correspondence>& pts, const CameraIntrinsics& K) {
  std::vector<cv::Point3d> ob;
  std::vector<cv::Point2d> im;
  for (const auto& c : pts) {
    ob.emplace_back(c.point_m.x(), c.point_m.y(), c.point_m.z());
    im.emplace_back(c.pixel.x(), c.pixel.y());
  }
  if (ob.size() < 4) return std::nullopt;
  cv::Mat rvec, tvec;
  const cv::Mat Km = CameraMatrix(K), D = DistCoeffs(K);
  if (!cv::solvePnP(ob, im, Km, D, rvec, tvec, false, cv::SOLVEPNP_SQPNP)) return std::nullopt;
  cv::solvePnPRefineLM(ob, im, Km, D, rvec, tvec);
  double p[6] = {rvec.at<double>(0), rvec.at<double>(1), rvec.at<double>(2),
                 tvec.at<double>(0), tvec.at<double>(1), tvec.at<double>(2)};
  return ArrayToPose(p);
}

// A conventional table frame on an axis (direction n, through point p) in the layout frame: z = n (upwards
// with the layout's z), origin where the axis meets the layout's plate plane z = 0, x towards boards[0]'s
// origin. Returns layout_from_table.
Eigen::Isometry3d TableFrameOnAxis(Eigen::Vector3d n, const Eigen::Vector3d& p, const BoardLayout& layout) {
  n.normalize();
  if (n.z() < 0) n = -n;
  const double s = -p.z() / n.z();
  const Eigen::Vector3d o = p + s * n;
  const Eigen::Vector3d b0 = layout.boards.empty() ? Eigen::Vector3d(Eigen::Vector3d::UnitX())
                                                   : Eigen::Vector3d(layout.boards[0].table_from_board.translation());
  Eigen::Vector3d x = (b0 - o) - (b0 - o).dot(n) * n;
  if (x.norm() < 1e-9) x = Eigen::Vector3d::UnitX() - n.x() * n;
  x.normalize();
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear().col(0) = x;
  T.linear().col(1) = n.cross(x);
  T.linear().col(2) = n;
  T.translation() = o;
  return T;
}

double WrapRad(double a) { return std::remainder(a, 2 * std::numbers::pi); }

// Per-view residual statistics.
void ViewStats(const std::vector<Eigen::Vector2d>& obs, const std::vector<Eigen::Vector2d>& rep, double& rms, double& mx) {
  double s = 0;
  mx = 0;
  for (std::size_t i = 0; i < obs.size(); ++i) {
    const double e = (obs[i] - rep[i]).norm();
    s += e * e;
    mx = std::max(mx, e);
  }
  rms = obs.empty() ? 0 : std::sqrt(s / obs.size());
}

IntrinsicsSigma SigmaFromCov(const Eigen::MatrixXd& C, bool same_f) {
  auto sd = [&](int i) { return std::sqrt(std::max(0.0, C(i, i))); };
  IntrinsicsSigma s;
  s.fx_px = sd(0);
  s.fy_px = same_f ? sd(0) : sd(1);
  s.cx_px = sd(2);
  s.cy_px = sd(3);
  s.k1 = sd(4);
  s.k2 = sd(5);
  s.p1 = sd(6);
  s.p2 = sd(7);
  s.k3 = sd(8);
  return s;
}

// Joint covariance of the given blocks (ambient space), scaled by the residual variance. Empty on failure.
Eigen::MatrixXd Covariance(ceres::Problem& problem, const std::vector<const double*>& blocks,
                           const std::vector<int>& sizes, double sigma2) {
  ceres::Covariance::Options co;
  co.algorithm_type = ceres::DENSE_SVD;
  co.null_space_rank = -1;
  co.num_threads = 1;
  ceres::Covariance cov(co);
  std::vector<std::pair<const double*, const double*>> pairs;
  for (std::size_t i = 0; i < blocks.size(); ++i)
    for (std::size_t j = i; j < blocks.size(); ++j) pairs.emplace_back(blocks[i], blocks[j]);
  int n = 0;
  for (int s : sizes) n += s;
  if (!cov.Compute(pairs, &problem)) return {};
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> C(n, n);
  if (!cov.GetCovarianceMatrix(blocks, C.data())) return {};
  return Eigen::MatrixXd(C) * sigma2;
}

void DegeneracyWarnings(const CameraIntrinsics& K, const IntrinsicsSigma& s, const CalibrationOptions& o,
                        std::vector<std::string>& warnings) {
  if (s.fx_px > o.warn_sigma_f_rel * K.fx_px || s.fy_px > o.warn_sigma_f_rel * K.fy_px || s.cx_px > o.warn_sigma_c_px ||
      s.cy_px > o.warn_sigma_c_px)
    warnings.push_back(fmt::format(
        "degenerate geometry: the intrinsics are poorly constrained (fx {:.1f} +- {:.2f} px, fy {:.1f} +- {:.2f} px, "
        "cx {:.1f} +- {:.2f} px, cy {:.1f} +- {:.2f} px): tilt the boards (views of boards at several angles "
        "to the optical axis fix the focal length)",
        K.fx_px, s.fx_px, K.fy_px, s.fy_px, K.cx_px, s.cx_px, K.cy_px, s.cy_px));
}

// Dense Schur for both problems: the per-view blocks (a turntable angle, a board pose) are
// eliminated, leaving the small system of the shared parameters.
ceres::Solver::Options SolverOptions(int max_iterations) {
  ceres::Solver::Options so;
  so.linear_solver_type = ceres::DENSE_SCHUR;
  so.max_num_iterations = max_iterations;
  so.function_tolerance = 1e-12;
  so.parameter_tolerance = 1e-12;
  so.gradient_tolerance = 1e-12;
  so.num_threads = 1;
  so.logging_type = ceres::SILENT;
  return so;
}

// ---------------------------------------------------------------------------------- turntable core

struct TTViewData {
  int input = 0;  // index into the input views
  std::vector<Correspondence> pts;  // layout frame
  Eigen::Isometry3d camera_from_layout;
};

struct TTCore {
  CameraIntrinsics K;
  CameraIntrinsics K0;
  Eigen::Isometry3d layout_from_table;
  Eigen::Isometry3d world_from_camera;
  std::vector<double> angle_rad;
  std::vector<double> angle_sigma_rad;
  std::vector<Eigen::Vector3d> pos_sigma;
  IntrinsicsSigma sigma;
  double axis_sigma_deg = 0;
  double rms = 0;
  int iterations = 0;
  bool cov_ok = false;
  // Per layout board: the refined layout_from_board correction (identity when not refined), applied to
  // the layout-frame points of that board: X' = board_correction[b] * X.
  std::vector<Eigen::Isometry3d> board_correction;
  std::vector<bool> board_refined;
  Eigen::Vector3d Point(const Correspondence& p) const {
    return p.board >= 0 && static_cast<std::size_t>(p.board) < board_correction.size()
               ? Eigen::Vector3d(board_correction[static_cast<std::size_t>(p.board)] * p.point_m)
               : p.point_m;
  }
};

// `hold_K`: the intrinsics held at K0 (only the poses, the axis and the angles solved).
TTCore SolveTurntable(const BoardLayout& layout, int w, int h, const std::vector<TTViewData>& vs,
                      const std::vector<double>& commanded_rad, const CameraIntrinsics& K0, const CalibrationOptions& o,
                      bool covariance, bool hold_K = false) {
  TTCore out;
  out.K0 = K0;
  // Axis from the camera centres in the layout frame: plane normal + circle centre.
  const int n = static_cast<int>(vs.size());
  std::vector<Eigen::Vector3d> c(n);
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (int i = 0; i < n; ++i) {
    c[i] = vs[i].camera_from_layout.inverse().translation();
    mean += c[i] / n;
  }
  Eigen::Matrix3d S = Eigen::Matrix3d::Zero();
  for (const auto& p : c) S += (p - mean) * (p - mean).transpose();
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(S, Eigen::ComputeFullU);
  Eigen::Vector3d axis = svd.matrixU().col(2);
  if (axis.z() < 0) axis = -axis;
  Eigen::Vector3d e1 = svd.matrixU().col(0), e2 = axis.cross(e1);
  // Kasa circle fit in the plane: x^2 + y^2 + D x + E y + F = 0
  Eigen::MatrixXd A(n, 3);
  Eigen::VectorXd b(n);
  for (int i = 0; i < n; ++i) {
    const double x = (c[i] - mean).dot(e1), y = (c[i] - mean).dot(e2);
    A.row(i) << x, y, 1;
    b(i) = -(x * x + y * y);
  }
  Eigen::Vector3d centre = mean;
  if (n >= 3) {
    const Eigen::Vector3d sol = A.colPivHouseholderQr().solve(b);
    centre = mean - 0.5 * sol(0) * e1 - 0.5 * sol(1) * e2;
  }
  const Eigen::Isometry3d layout_from_table0 = TableFrameOnAxis(axis, centre, layout);
  const Eigen::Isometry3d table0_from_layout = layout_from_table0.inverse();

  // Angles: the camera centre's azimuth about the axis; world = table at the reference view's angle.
  std::vector<double> ang(n);
  std::vector<Eigen::Isometry3d> table_from_camera(n);
  for (int i = 0; i < n; ++i) table_from_camera[i] = table0_from_layout * vs[i].camera_from_layout.inverse();
  auto az = [&](int i) { const Eigen::Vector3d t = table_from_camera[i].translation(); return std::atan2(t.y(), t.x()); };
  const double az_ref = az(0);
  ang[0] = commanded_rad[0];
  for (int i = 1; i < n; ++i) {
    // Rz(a_i) c_i = c_world = Rz(a_0) c_0  =>  a_i = a_0 + az_0 - az_i
    const double a = ang[0] + az_ref - az(i);
    ang[i] = commanded_rad[i] + WrapRad(a - commanded_rad[i]);
  }
  const Eigen::Isometry3d world_from_camera0 = Rz(ang[0]) * table_from_camera[0];

  std::array<double, 9> intr = ToArray(K0);
  std::array<double, 6> cw = PoseToArray(world_from_camera0.inverse());
  std::array<double, 4> ax{0, 0, 0, 0};
  // Board corrections: every board but boards[0] (the gauge: it defines the table's x) that is seen in
  // at least `refine_boards_min_views` views, when options.refine_boards.
  const std::size_t nb = layout.boards.size();
  std::vector<std::array<double, 6>> board(nb, std::array<double, 6>{0, 0, 0, 0, 0, 0});
  std::vector<Eigen::Vector3d> board_centre(nb, Eigen::Vector3d::Zero());
  std::vector<bool> refine(nb, false);
  {
    std::vector<int> tags_in(nb, 0);
    for (const auto& t : layout.AllTags()) {
      for (const auto& corner : t.corners_table) board_centre[static_cast<std::size_t>(t.board)] += corner;
      tags_in[static_cast<std::size_t>(t.board)] += 4;
    }
    std::vector<std::set<int>> seen(nb);
    for (int i = 0; i < n; ++i)
      for (const auto& p : vs[i].pts)
        if (p.board >= 0 && static_cast<std::size_t>(p.board) < nb) seen[static_cast<std::size_t>(p.board)].insert(i);
    for (std::size_t bi = 0; bi < nb; ++bi) {
      if (tags_in[bi] > 0) board_centre[bi] /= tags_in[bi];
      refine[bi] = o.refine_boards && bi > 0 && static_cast<int>(seen[bi].size()) >= o.refine_boards_min_views;
    }
  }
  ceres::Problem problem;
  int residuals = 0;
  const Eigen::Matrix3d R0 = table0_from_layout.linear();
  const Eigen::Vector3d t0 = table0_from_layout.translation();
  for (int i = 0; i < n; ++i)
    for (const auto& p : vs[i].pts) {
      ceres::LossFunction* loss = o.huber_px > 0 ? new ceres::HuberLoss(o.huber_px) : nullptr;
      const std::size_t bi = static_cast<std::size_t>(p.board);
      if (p.board >= 0 && bi < nb && refine[bi]) {
        auto* f = new ceres::AutoDiffCostFunction<TurntableBoardResidual, 2, 9, 6, 4, 1, 6>(new TurntableBoardResidual{
            p.point_m - board_centre[bi], board_centre[bi], R0, t0, p.pixel, o.fix_aspect});
        problem.AddResidualBlock(f, loss, intr.data(), cw.data(), ax.data(), &ang[i], board[bi].data());
      } else {
        auto* f = new ceres::AutoDiffCostFunction<TurntableResidual, 2, 9, 6, 4, 1>(
            new TurntableResidual{table0_from_layout * p.point_m, p.pixel, o.fix_aspect});
        problem.AddResidualBlock(f, loss, intr.data(), cw.data(), ax.data(), &ang[i]);
      }
      residuals += 2;
    }
  if (hold_K)
    problem.SetParameterBlockConstant(intr.data());
  else
    SetIntrinsicsManifold(problem, intr.data(), o);
  problem.SetParameterBlockConstant(&ang[0]);
  ceres::Solver::Summary summary;
  // Dense Schur eliminates the per-view angles (one per residual), leaving a 19 x 19 system: about
  // half the time of dense QR on the full Jacobian, the same solution.
  ceres::Solve(SolverOptions(o.max_iterations), &problem, &summary);
  out.iterations = static_cast<int>(summary.iterations.size());

  FromArray(intr, o.fix_aspect, out.K);
  out.K.width_px = w;
  out.K.height_px = h;
  // the refined table frame (Delta applied), then made conventional again
  Eigen::Isometry3d delta = Eigen::Isometry3d::Identity();
  {
    const double r[3] = {ax[0], ax[1], 0};
    double p[6] = {r[0], r[1], r[2], ax[2], ax[3], 0};
    delta = ArrayToPose(p);
  }
  const Eigen::Isometry3d layout_from_table1 = layout_from_table0 * delta;
  const Eigen::Isometry3d layout_from_table =
      TableFrameOnAxis(layout_from_table1.linear().col(2), layout_from_table1.translation(), layout);
  const Eigen::Isometry3d table_from_table1 = layout_from_table.inverse() * layout_from_table1;  // Rz(b) Tz(s)
  out.layout_from_table = layout_from_table;
  out.world_from_camera = table_from_table1 * ArrayToPose(cw.data()).inverse();
  out.angle_rad = ang;
  out.board_correction.assign(nb, Eigen::Isometry3d::Identity());
  out.board_refined = refine;
  for (std::size_t bi = 0; bi < nb; ++bi) {
    if (!refine[bi]) continue;
    const double r[6] = {board[bi][0], board[bi][1], board[bi][2], 0, 0, 0};
    Eigen::Isometry3d T = ArrayToPose(r);  // rotation about the board centre, then the translation
    T.translation() = board_centre[bi] + Eigen::Vector3d(board[bi][3], board[bi][4], board[bi][5]) - T.linear() * board_centre[bi];
    out.board_correction[bi] = T;
  }

  double ss = 0;
  int np = 0;
  {
    std::vector<double> rr;
    double cost = 0;
    ceres::Problem::EvaluateOptions eo;
    eo.apply_loss_function = false;
    problem.Evaluate(eo, &cost, &rr, nullptr, nullptr);
    for (double r : rr) ss += r * r;
    np = 9 + 6 + 4 + n - 1 - (o.fix_aspect ? 1 : 0) - (o.fix_k3 ? 1 : 0) - (o.fix_tangential ? 2 : 0) +
         6 * static_cast<int>(std::count(refine.begin(), refine.end(), true));
    out.rms = std::sqrt(ss / std::max(1, residuals / 2));
  }
  out.angle_sigma_rad.assign(n, 0);
  out.pos_sigma.assign(n, Eigen::Vector3d::Zero());
  if (covariance) {
    const double sigma2 = ss / std::max(1, residuals - np);
    std::vector<const double*> blocks = {intr.data(), cw.data(), ax.data()};
    std::vector<int> sizes = {9, 6, 4};
    for (int i = 1; i < n; ++i) {
      blocks.push_back(&ang[i]);
      sizes.push_back(1);
    }
    const Eigen::MatrixXd C = Covariance(problem, blocks, sizes, sigma2);
    if (C.size() > 0) {
      out.cov_ok = true;
      out.sigma = SigmaFromCov(C, o.fix_aspect);
      out.axis_sigma_deg = std::sqrt(std::max(0.0, C(15, 15) + C(16, 16))) / kDeg;
      // camera centre in the (refined) table frame: Rz(-a) * c_world(cw), numeric Jacobian over cw and a
      for (int i = 0; i < n; ++i) {
        auto centre_of = [&](const std::array<double, 6>& p, double a) {
          return Eigen::Vector3d(Rz(-a) * ArrayToPose(p.data()).inverse().translation());
        };
        const int ia = i == 0 ? -1 : 19 + i - 1;
        Eigen::Matrix<double, 3, 7> J;
        for (int k = 0; k < 7; ++k) {
          constexpr double hh = 1e-7;
          std::array<double, 6> pp = cw, pm = cw;
          double ap = ang[i], am = ang[i];
          if (k < 6) {
            pp[k] += hh;
            pm[k] -= hh;
          } else {
            ap += hh;
            am -= hh;
          }
          J.col(k) = (centre_of(pp, ap) - centre_of(pm, am)) / (2 * hh);
        }
        Eigen::Matrix<double, 7, 7> Ci = Eigen::Matrix<double, 7, 7>::Zero();
        Ci.block<6, 6>(0, 0) = C.block(9, 9, 6, 6);
        if (ia >= 0) {
          Ci(6, 6) = C(ia, ia);
          Ci.block<6, 1>(0, 6) = C.block(9, ia, 6, 1);
          Ci.block<1, 6>(6, 0) = C.block(ia, 9, 1, 6);
          out.angle_sigma_rad[i] = std::sqrt(std::max(0.0, C(ia, ia)));
        }
        out.pos_sigma[i] = (J * Ci * J.transpose()).diagonal().cwiseMax(0).cwiseSqrt();
      }
    }
  }
  return out;
}

// Each board's refined pose against the layout file's (the correction of `core`).
std::vector<TurntableCalibration::BoardResult> BoardResults(const BoardLayout& layout, const std::vector<TTViewData>& vd,
                                                            const TTCore& core) {
  std::vector<TurntableCalibration::BoardResult> out;
  std::vector<std::set<int>> seen(layout.boards.size());
  for (std::size_t i = 0; i < vd.size(); ++i)
    for (const auto& p : vd[i].pts)
      if (p.board >= 0 && static_cast<std::size_t>(p.board) < seen.size()) seen[static_cast<std::size_t>(p.board)].insert(static_cast<int>(i));
  std::vector<Eigen::Vector3d> centre(layout.boards.size(), Eigen::Vector3d::Zero());
  std::vector<int> nc(layout.boards.size(), 0);
  for (const auto& t : layout.AllTags())
    for (const auto& c : t.corners_table) {
      centre[static_cast<std::size_t>(t.board)] += c;
      ++nc[static_cast<std::size_t>(t.board)];
    }
  for (std::size_t b = 0; b < layout.boards.size(); ++b) {
    TurntableCalibration::BoardResult br;
    br.name = layout.boards[b].name;
    br.views = static_cast<int>(seen[b].size());
    br.layout_from_board_nominal = layout.boards[b].table_from_board;
    br.refined = b < core.board_refined.size() && core.board_refined[b];
    const Eigen::Isometry3d corr = b < core.board_correction.size() ? core.board_correction[b] : Eigen::Isometry3d::Identity();
    br.layout_from_board = corr * br.layout_from_board_nominal;
    const Eigen::Vector3d c = nc[b] ? Eigen::Vector3d(centre[b] / nc[b]) : Eigen::Vector3d::Zero();
    br.shift_mm = (corr * c - c).norm() * 1e3;
    br.rotation_deg = Eigen::AngleAxisd(corr.linear()).angle() / kDeg;
    out.push_back(br);
  }
  return out;
}

}  // namespace

std::pair<double, double> ProjectionDifference(const CameraIntrinsics& a, const CameraIntrinsics& b) {
  double mx = 0, ss = 0;
  int n = 0;
  for (int j = 0; j < 24; ++j)
    for (int i = 0; i < 32; ++i) {
      const Eigen::Vector2d p((i + 0.5) * a.width_px / 32.0 - 0.5, (j + 0.5) * a.height_px / 24.0 - 0.5);
      const auto q = b.Project(a.Unproject(p));
      if (!q) continue;
      const double e = (*q - p).norm();
      mx = std::max(mx, e);
      ss += e * e;
      ++n;
    }
  return {mx, n ? std::sqrt(ss / n) : 0.0};
}

double DistortionDifference(const CameraIntrinsics& truth, const CameraIntrinsics& estimate) {
  CameraIntrinsics e = truth;
  e.k1 = estimate.k1;
  e.k2 = estimate.k2;
  e.p1 = estimate.p1;
  e.p2 = estimate.p2;
  e.k3 = estimate.k3;
  double mx = 0;
  for (int j = 0; j <= 24; ++j)
    for (int i = 0; i <= 32; ++i) {
      const Eigen::Vector2d p(i * (truth.width_px - 1) / 32.0, j * (truth.height_px - 1) / 24.0);
      const Eigen::Vector3d ray = truth.Unproject(p);
      const auto q = e.Project(ray);
      if (q) mx = std::max(mx, (*q - p).norm());
    }
  return mx;
}

TurntableCalibration CalibrateTurntable(const BoardLayout& layout, int w, int h, const std::vector<TurntableView>& views,
                                        const CalibrationOptions& o) {
  o.Check();
  layout.Check();
  if (w <= 0 || h <= 0) throw InputError("CalibrateTurntable: the image size must be positive");
  TurntableCalibration out;
  out.views.resize(views.size());
  // planar groups per (view, board) for the initialisation, table-frame points per view
  std::vector<std::vector<Correspondence>> groups;
  std::vector<int> usable;
  std::vector<std::vector<Correspondence>> table_pts(views.size());
  for (std::size_t v = 0; v < views.size(); ++v) {
    auto& r = out.views[v];
    r.index = views[v].index;
    r.background = views[v].background;
    r.commanded_deg = views[v].commanded_deg;
    FrameTags ft;
    ft.tags = views[v].tags;
    r.tags = static_cast<int>(ft.tags.size());
    if (r.tags == 0) {
      r.excluded = "no board tag found";
      continue;
    }
    if (r.tags < o.min_tags_per_view) {
      r.excluded = fmt::format("only {} tag(s) found (min_tags_per_view {})", r.tags, o.min_tags_per_view);
      continue;
    }
    table_pts[v] = TagCorrespondences(ft, layout, false);
    const auto board_pts = TagCorrespondences(ft, layout, true);
    std::map<int, std::vector<Correspondence>> by_board;
    for (const auto& c : board_pts) by_board[c.board].push_back(c);
    for (auto& [b, g] : by_board)
      if (g.size() >= 8) groups.push_back(std::move(g));
    usable.push_back(static_cast<int>(v));
  }
  for (const auto& r : out.views)
    if (!r.excluded.empty()) {
      out.warnings.push_back(fmt::format("{} excluded: {}", ViewName(r), r.excluded));
      spdlog::warn("calibrate: {} excluded: {}", ViewName(r), r.excluded);
    }
  if (static_cast<int>(usable.size()) < o.min_views)
    throw InputError(fmt::format("calibration needs at least {} usable views (each with {}+ board tags); found {} of {}",
                                 o.min_views, o.min_tags_per_view, usable.size(), views.size()));
  if (groups.size() < 3)
    throw InputError(fmt::format("calibration needs at least 3 board views with 2+ tags each to initialise the "
                                 "intrinsics; found {}",
                                 groups.size()));
  // cap the initialisation's groups (spread over the sequence) for speed: cv::calibrateCamera's dense LM
  // costs ~(9 + 6 n)^2 per iteration; the joint refinement uses every view anyway
  constexpr std::size_t kMaxGroups = 16;
  if (groups.size() > kMaxGroups) {
    std::vector<std::vector<Correspondence>> g2;
    for (std::size_t i = 0; i < kMaxGroups; ++i) g2.push_back(groups[i * groups.size() / kMaxGroups]);
    groups.swap(g2);
  }
  const CameraIntrinsics K0 = InitialIntrinsics(w, h, groups, o);
  out.initial_camera = K0;

  std::map<int, Eigen::Vector3d> normals;
  for (const auto& t : layout.AllTags()) normals[t.id] = t.normal_table;
  std::vector<TTViewData> vd;
  std::vector<double> cmd;
  for (int v : usable) {
    auto pose = SolvePose(table_pts[v], K0);
    if (!pose) {
      out.views[v].excluded = "solvePnP failed";
      out.warnings.push_back(fmt::format("{} excluded: solvePnP failed", ViewName(out.views[v])));
      continue;
    }
    // drop the corners of tags seen too obliquely
    std::vector<Correspondence> kept;
    const Eigen::Vector3d cam = pose->inverse().translation();
    const double cos_max = std::cos(o.max_view_angle_deg * kDeg);
    int dropped = 0;
    std::map<int, double> oblique_deg;  // tag -> its most oblique corner's angle
    for (const auto& p : table_pts[v]) {
      const auto it = normals.find(p.tag);
      const Eigen::Vector3d ray = (cam - p.point_m).normalized();
      if (it != normals.end() && ray.dot(it->second) < cos_max) {
        ++dropped;
        auto& a = oblique_deg[p.tag];
        a = std::max(a, std::acos(std::clamp(ray.dot(it->second), -1.0, 1.0)) / kDeg);
        continue;
      }
      kept.push_back(p);
    }
    if (kept.size() < 8) {
      kept = table_pts[v];  // keep a view that only has oblique tags
    } else if (dropped > 0) {
      spdlog::debug("calibrate: view {}: {} oblique corners left out", views[v].index, dropped);
      for (const auto& [t, a] : oblique_deg)
        out.views[v].tags_left_out[t] =
            fmt::format("seen {:.1f} deg from its normal (max_view_angle_deg {})", a, o.max_view_angle_deg);
    }
    vd.push_back({v, kept, *pose});
    cmd.push_back(views[v].commanded_deg * kDeg);
  }
  if (static_cast<int>(vd.size()) < std::max(3, o.min_views))
    throw InputError(fmt::format("calibration needs at least {} views with a pose to find the axis; found {}",
                                 std::max(3, o.min_views), vd.size()));

  // Both passes: each solved alone, the two cameras compared (world = the table at its first view's
  // commanded angle in both). A camera moved between the passes breaks the one-camera model (and the
  // background subtraction): the background pass is then left out.
  {
    std::vector<TTViewData> pa, pb;
    std::vector<double> ca, cb;
    for (std::size_t i = 0; i < vd.size(); ++i) {
      const bool bg = out.views[vd[i].input].background;
      (bg ? pb : pa).push_back(vd[i]);
      (bg ? cb : ca).push_back(cmd[i]);
    }
    if (pa.size() >= 3 && pb.size() >= 3) {
      CalibrationOptions po = o;
      po.refine_boards = false;  // the comparison is of the cameras; 20 views per pass fix the boards poorly
      // the object pass alone, then the background pass with the object pass's intrinsics held: a turned
      // camera shifts the image, which a free principal point would absorb
      const TTCore ra = SolveTurntable(layout, w, h, pa, ca, K0, po, false);
      const TTCore rb = SolveTurntable(layout, w, h, pb, cb, ra.K, po, false, true);
      // both in the layout frame: layout_from_camera at angle 0
      const Eigen::Isometry3d A = ra.layout_from_table * ra.world_from_camera, B = rb.layout_from_table * rb.world_from_camera;
      auto& pc = out.passes;
      pc.done = true;
      pc.shift_mm = (A.translation() - B.translation()).norm() * 1e3;
      pc.rotation_deg = Eigen::AngleAxisd(A.linear().transpose() * B.linear()).angle() / kDeg;
      pc.moved = pc.shift_mm > o.moved_camera_mm || pc.rotation_deg > o.moved_camera_deg;
      if (pc.moved) {
        const std::string why = fmt::format(
            "the camera moved between the passes: the background pass's camera is {:.2f} mm and {:.3f} deg from the "
            "object pass's (moved_camera_mm {}, moved_camera_deg {})",
            pc.shift_mm, pc.rotation_deg, o.moved_camera_mm, o.moved_camera_deg);
        out.warnings.push_back(why + ": the background pass is left out, and its frames do not match the object "
                                     "pass's for the background subtraction");
        spdlog::warn("calibrate: {}", out.warnings.back());
        for (const auto& v : pb) out.views[v.input].excluded = why;
        vd = pa;
        cmd = ca;
      }
    }
  }
  // The board check: once more with the boards' poses free; a board off its layout pose switches the
  // refinement on (with a warning, below).
  CalibrationOptions oo = o;
  if (!o.refine_boards && o.check_boards && layout.boards.size() > 1) {
    CalibrationOptions bo = o;
    bo.refine_boards = true;
    out.board_check = BoardResults(layout, vd, SolveTurntable(layout, w, h, vd, cmd, K0, bo, false));
    for (const auto& br : out.board_check)
      if (br.refined && (br.shift_mm > o.board_shift_mm || br.rotation_deg > o.board_rotation_deg)) oo.refine_boards = true;
  }
  TTCore core = SolveTurntable(layout, w, h, vd, cmd, K0, oo, o.outlier_px <= 0);
  if (o.outlier_px > 0) {
    const double limit = std::max(o.outlier_px, 5 * core.rms);
    const Eigen::Isometry3d table_from_layout0 = core.layout_from_table.inverse();
    for (std::size_t i = 0; i < vd.size(); ++i) {
      const Eigen::Isometry3d camera_from_layout =
          (Rz(-core.angle_rad[i]) * core.world_from_camera).inverse() * table_from_layout0;
      std::set<int> bad;
      for (const auto& p : vd[i].pts) {
        const auto q = core.K.Project(camera_from_layout * core.Point(p));
        if (!q || (*q - p.pixel).norm() > limit) bad.insert(p.tag);
      }
      if (bad.empty()) continue;
      std::vector<Correspondence> kept;
      for (const auto& p : vd[i].pts)
        if (!bad.count(p.tag)) kept.push_back(p);
      auto& r = out.views[vd[i].input];
      if (kept.size() < 8) {  // fewer than 2 tags fit: the view itself is wrong (a moved camera, a bad frame)
        r.excluded = fmt::format("{} of its {} tags are more than {:.2f} px from the model fitted to the other views",
                                 bad.size(), bad.size() + kept.size() / 4, limit);
        out.warnings.push_back(fmt::format("{} excluded: {}", ViewName(r), r.excluded));
        spdlog::warn("calibrate: {} excluded: {}", ViewName(r), r.excluded);
        vd[i].pts.clear();
        continue;
      }
      for (int t : bad) {
        r.tags_left_out[t] = fmt::format("an outlier: a corner > {:.2f} px from the model (partly hidden?)", limit);
        out.warnings.push_back(fmt::format("{}: tag {} dropped as an outlier (a corner > {:.2f} px from the model: "
                                           "partly hidden?)",
                                           ViewName(r), t, limit));
      }
      out.outlier_tags += static_cast<int>(bad.size());
      vd[i].pts = kept;
    }
    for (std::size_t i = vd.size(); i-- > 0;)
      if (vd[i].pts.empty()) {
        vd.erase(vd.begin() + static_cast<long>(i));
        cmd.erase(cmd.begin() + static_cast<long>(i));
      }
    if (static_cast<int>(vd.size()) < std::max(3, o.min_views))
      throw InputError(fmt::format("calibration needs at least {} views that fit the model; {} remain after the "
                                   "outlier check (see the warnings)",
                                   std::max(3, o.min_views), vd.size()));
  }
  // Cross-validation: the views split in two halves (alternate views), each solved alone from the same
  // start; the two cameras' projections compared. Two independent problems, started now so that they
  // run beside the final solve when there are cores for it (vd and cmd are only read from here on).
  std::vector<TTViewData> cv_a, cv_b;
  std::vector<double> cv_ca, cv_cb;
  std::optional<TTCore> cv_ra, cv_rb;
  tbb::task_group cv_tasks;  // waited for below (and on unwinding by its destructor)
  const bool cv_run = o.cross_validate && [&] {
    for (std::size_t i = 0; i < vd.size(); ++i) {
      (i % 2 ? cv_b : cv_a).push_back(vd[i]);
      (i % 2 ? cv_cb : cv_ca).push_back(cmd[i]);
    }
    return cv_a.size() >= 3 && cv_b.size() >= 3;
  }();
  const bool cv_parallel = cv_run && o.threads != 1 && std::thread::hardware_concurrency() > 1;
  if (cv_parallel) {
    cv_tasks.run([&] { cv_ra = SolveTurntable(layout, w, h, cv_a, cv_ca, K0, oo, false); });
    cv_tasks.run([&] { cv_rb = SolveTurntable(layout, w, h, cv_b, cv_cb, K0, oo, false); });
  }
  if (o.outlier_px > 0) core = SolveTurntable(layout, w, h, vd, cmd, K0, oo, true);
  out.camera = core.K;
  out.sigma = core.sigma;
  out.rms_px = core.rms;
  out.layout_from_table = core.layout_from_table;
  out.axis_in_layout = core.layout_from_table.linear().col(2);
  out.axis_sigma_deg = core.axis_sigma_deg;
  out.world_from_camera = core.world_from_camera;
  out.iterations = core.iterations;
  out.views_used = static_cast<int>(vd.size());
  out.boards = BoardResults(layout, vd, core);
  out.boards_refined = oo.refine_boards;
  for (const auto& br : out.boards)
    if (br.refined && (br.shift_mm > o.board_shift_mm || br.rotation_deg > o.board_rotation_deg))
      out.warnings.push_back(fmt::format("board {} stands {:.2f} mm and {:.2f} deg from its pose in the layout file "
                                         "(board_shift_mm {}, board_rotation_deg {}): the calibration uses the refined "
                                         "pose (calibration.json boards); measure the layout again, or keep the refined "
                                         "pose",
                                         br.name, br.shift_mm, br.rotation_deg, o.board_shift_mm, o.board_rotation_deg));
  const Eigen::Isometry3d table_from_layout = core.layout_from_table.inverse();
  double prev_a[2] = {0, 0}, prev_c[2] = {0, 0};  // per pass: object, background
  bool have_prev[2] = {false, false};
  for (std::size_t i = 0; i < vd.size(); ++i) {
    auto& r = out.views[vd[i].input];
    const int pass = r.background ? 1 : 0;
    r.used = true;
    r.corners = static_cast<int>(vd[i].pts.size());
    out.corners += r.corners;
    r.angle_deg = core.angle_rad[i] / kDeg;
    r.angle_sigma_deg = core.angle_sigma_rad[i] / kDeg;
    r.angle_error_deg = r.angle_deg - r.commanded_deg;
    if (have_prev[pass]) {
      r.step_error_deg = (r.angle_deg - prev_a[pass]) - (r.commanded_deg - prev_c[pass]);
      r.missed_step = std::abs(r.step_error_deg) > o.missed_step_deg;
      if (r.missed_step)
        out.warnings.push_back(fmt::format("{}: the step from the previous view is {:.3f} deg off the commanded "
                                           "one (> {} deg): a missed step?",
                                           ViewName(r), r.step_error_deg, o.missed_step_deg));
    }
    have_prev[pass] = true;
    prev_a[pass] = r.angle_deg;
    prev_c[pass] = r.commanded_deg;
    r.table_from_camera = Rz(-core.angle_rad[i]) * core.world_from_camera;
    r.position_sigma_m = core.pos_sigma[i];
    const Eigen::Isometry3d camera_from_layout = r.table_from_camera.inverse() * table_from_layout;
    for (const auto& p : vd[i].pts) {
      const auto q = core.K.Project(camera_from_layout * core.Point(p));
      r.residuals.observed_px.push_back(p.pixel);
      r.residuals.reprojected_px.push_back(q ? *q : Eigen::Vector2d(-1e9, -1e9));
      r.residuals.tag.push_back(p.tag);
    }
    ViewStats(r.residuals.observed_px, r.residuals.reprojected_px, r.rms_px, r.max_px);
  }
  if (!core.cov_ok) out.warnings.push_back("the parameters' covariance could not be computed (degenerate geometry?)");
  DegeneracyWarnings(out.camera, out.sigma, o, out.warnings);

  if (o.cross_validate) {
    auto& cv = out.cross_validation;
    cv.views_a = static_cast<int>(cv_a.size());
    cv.views_b = static_cast<int>(cv_b.size());
    if (cv_run) {
      if (cv_parallel) cv_tasks.wait();  // rethrows a half's error
      const TTCore ra = cv_parallel ? *cv_ra : SolveTurntable(layout, w, h, cv_a, cv_ca, K0, oo, false);
      const TTCore rb = cv_parallel ? *cv_rb : SolveTurntable(layout, w, h, cv_b, cv_cb, K0, oo, false);
      std::tie(cv.max_px, cv.rms_px) = ProjectionDifference(ra.K, rb.K);
      cv.done = true;
    } else {
      cv.note = "fewer than 3 views in a half";
    }
  }
  for (const auto& wmsg : out.warnings) spdlog::debug("calibrate: {}", wmsg);
  return out;
}

// ------------------------------------------------------------------------------ intrinsics only

namespace {

struct IntrCore {
  CameraIntrinsics K;
  IntrinsicsSigma sigma;
  std::vector<Eigen::Isometry3d> poses;
  double rms = 0;
  bool cov_ok = false;
};

IntrCore SolveIntrinsics(int w, int h, const std::vector<const std::vector<Correspondence>*>& pts,
                         const std::vector<Eigen::Isometry3d>& init_poses, const CameraIntrinsics& K0,
                         const CalibrationOptions& o, bool covariance) {
  IntrCore out;
  std::array<double, 9> intr = ToArray(K0);
  std::vector<std::array<double, 6>> poses;
  for (const auto& p : init_poses) poses.push_back(PoseToArray(p));
  ceres::Problem problem;
  int residuals = 0;
  for (std::size_t v = 0; v < pts.size(); ++v)
    for (const auto& c : *pts[v]) {
      auto* f = new ceres::AutoDiffCostFunction<PoseResidual, 2, 9, 6>(new PoseResidual{c.point_m, c.pixel, o.fix_aspect});
      problem.AddResidualBlock(f, o.huber_px > 0 ? new ceres::HuberLoss(o.huber_px) : nullptr, intr.data(),
                               poses[v].data());
      residuals += 2;
    }
  SetIntrinsicsManifold(problem, intr.data(), o);
  ceres::Solver::Summary summary;
  ceres::Solve(SolverOptions(o.max_iterations), &problem, &summary);
  FromArray(intr, o.fix_aspect, out.K);
  out.K.width_px = w;
  out.K.height_px = h;
  for (const auto& p : poses) out.poses.push_back(ArrayToPose(p.data()));
  std::vector<double> rr;
  double cost = 0;
  ceres::Problem::EvaluateOptions eo;
  eo.apply_loss_function = false;
  problem.Evaluate(eo, &cost, &rr, nullptr, nullptr);
  double ss = 0;
  for (double r : rr) ss += r * r;
  out.rms = std::sqrt(ss / std::max(1, residuals / 2));
  if (covariance) {
    const int np = 9 + 6 * static_cast<int>(pts.size()) - (o.fix_aspect ? 1 : 0) - (o.fix_k3 ? 1 : 0) -
                   (o.fix_tangential ? 2 : 0);
    const Eigen::MatrixXd C = Covariance(problem, {intr.data()}, {9}, ss / std::max(1, residuals - np));
    if (C.size() > 0) {
      out.cov_ok = true;
      out.sigma = SigmaFromCov(C, o.fix_aspect);
    }
  }
  return out;
}

}  // namespace

IntrinsicsCalibration CalibrateIntrinsics(int w, int h, const std::vector<IntrinsicsView>& views,
                                          const CalibrationOptions& o,
                                          const std::vector<std::vector<Correspondence>>& board_frame_points) {
  o.Check();
  if (w <= 0 || h <= 0) throw InputError("CalibrateIntrinsics: the image size must be positive");
  IntrinsicsCalibration out;
  out.views.resize(views.size());
  std::vector<std::vector<Correspondence>> groups;
  std::vector<int> usable;
  for (std::size_t v = 0; v < views.size(); ++v) {
    auto& r = out.views[v];
    r.name = views[v].name;
    if (views[v].points.size() < 8) {
      r.excluded = views[v].points.empty() ? "no target found" : "fewer than 8 target points";
      out.warnings.push_back("view " + r.name + " excluded: " + r.excluded);
      spdlog::warn("calibrate intrinsics: view {} excluded: {}", r.name, r.excluded);
      continue;
    }
    const auto& bp = v < board_frame_points.size() && !board_frame_points[v].empty() ? board_frame_points[v] : views[v].points;
    std::map<int, std::vector<Correspondence>> by_board;
    for (const auto& c : bp) by_board[c.board].push_back(c);
    for (auto& [b, g] : by_board)
      if (g.size() >= 8) groups.push_back(std::move(g));
    usable.push_back(static_cast<int>(v));
  }
  if (static_cast<int>(usable.size()) < std::max(3, o.min_views))
    throw InputError(fmt::format("intrinsic calibration needs at least {} views showing the target; found {} of {}",
                                 std::max(3, o.min_views), usable.size(), views.size()));
  const CameraIntrinsics K0 = InitialIntrinsics(w, h, groups, o);
  std::vector<const std::vector<Correspondence>*> pts;
  std::vector<Eigen::Isometry3d> init;
  std::vector<int> used;
  for (int v : usable) {
    const auto pose = SolvePose(views[v].points, K0);
    if (!pose) {
      out.views[v].excluded = "solvePnP failed";
      continue;
    }
    pts.push_back(&views[v].points);
    init.push_back(*pose);
    used.push_back(v);
  }
  if (static_cast<int>(used.size()) < std::max(3, o.min_views))
    throw InputError(fmt::format("intrinsic calibration needs at least {} views with a pose; found {}",
                                 std::max(3, o.min_views), used.size()));
  const IntrCore core = SolveIntrinsics(w, h, pts, init, K0, o, true);
  out.camera = core.K;
  out.sigma = core.sigma;
  out.rms_px = core.rms;
  out.views_used = static_cast<int>(used.size());
  for (std::size_t i = 0; i < used.size(); ++i) {
    auto& r = out.views[used[i]];
    r.used = true;
    r.camera_from_target = core.poses[i];
    r.corners = static_cast<int>(pts[i]->size());
    out.corners += r.corners;
    for (const auto& c : *pts[i]) {
      const auto q = core.K.Project(core.poses[i] * c.point_m);
      r.residuals.observed_px.push_back(c.pixel);
      r.residuals.reprojected_px.push_back(q ? *q : Eigen::Vector2d(-1e9, -1e9));
      r.residuals.tag.push_back(c.tag);
    }
    ViewStats(r.residuals.observed_px, r.residuals.reprojected_px, r.rms_px, r.max_px);
  }
  if (!core.cov_ok) out.warnings.push_back("the parameters' covariance could not be computed (degenerate geometry?)");
  DegeneracyWarnings(out.camera, out.sigma, o, out.warnings);
  if (o.cross_validate) {
    std::vector<const std::vector<Correspondence>*> pa, pb;
    std::vector<Eigen::Isometry3d> ia, ib;
    for (std::size_t i = 0; i < pts.size(); ++i) {
      (i % 2 ? pb : pa).push_back(pts[i]);
      (i % 2 ? ib : ia).push_back(init[i]);
    }
    auto& cv = out.cross_validation;
    cv.views_a = static_cast<int>(pa.size());
    cv.views_b = static_cast<int>(pb.size());
    if (pa.size() >= 3 && pb.size() >= 3) {
      const IntrCore a = SolveIntrinsics(w, h, pa, ia, K0, o, false);
      const IntrCore b = SolveIntrinsics(w, h, pb, ib, K0, o, false);
      std::tie(cv.max_px, cv.rms_px) = ProjectionDifference(a.K, b.K);
      cv.done = true;
    } else {
      cv.note = "fewer than 3 views in a half";
    }
  }
  return out;
}

}  // namespace ngarig::calib
