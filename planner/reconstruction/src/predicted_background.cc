// The predicted background (SilhouetteMethod::kPredicted): each view's empty-turntable image is
// predicted from the other views, then the background difference runs against it as it does against a
// recorded background pass.
//
// What lies behind the object is of two kinds. The plate turns with the table: a point of it keeps its
// table-frame position, so every view that sees it sees the same colour (a plane under fixed lights,
// seen from one ring of directions). The room stands still: a pixel whose ray misses the plate shows
// the same colour in every view of the same camera. The object also turns with the table, but a plate
// point that it hides is hidden behind different points of the object in different views, and those
// are shaded differently (the lights stand still while the object turns), so they rarely agree.
// The prediction of a plate point is therefore the colour most of the views that see it agree on
// (the mode: the sample with the most others within the tolerance); a point fewer than
// kMinAgreeingFraction of its views agree on is not predicted.
//
// Two cases this cannot tell apart: a plate point under the object seen through an object of one
// colour whose shading does not change as it turns (a centred cylinder of one colour looks the same
// in every view), and a room pixel that such an object hides in every view. A prediction inside the
// object's region is therefore kept only when its colour is common in the same kind of background
// seen where the object cannot be (plate points outside the region's disc, room pixels outside the
// region's image): an object coloured like neither is found even then. Pixels without a prediction
// are object (the hull of the other views rules them out).
//
// Where the prediction itself can be off (on the plate's texture, a pixel or two through two
// calibrated poses; next to the object's outline, where blur or JPEG ringing spills its contrast onto
// the plate), a plate pixel that the prediction does not explain is background when its colour is one
// of the plate's own.
#include <tbb/parallel_for.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <tuple>

#include <opencv2/imgproc.hpp>
#include <opencv2/photo.hpp>

#include <spdlog/spdlog.h>

#include "parallel.h"
#include "ngarig/planner/silhouette.h"
#include "silhouette_impl.h"

namespace ngarig::planner::detail {
namespace {

// A colour sample of one view agrees with another when no channel differs by more than this many
// 8-bit levels: at least kMinAgreeLevels (the plate's edges resampled at different scales in
// different views: measured on the simulated rig, whose sensor noise alone would allow 5), more
// where the camera is noisier: kNoiseSigmas standard deviations of the difference between two views
// of the room (MeasureAgreeLevels).
constexpr int kMinAgreeLevels = 14;
constexpr double kNoiseSigmas = 4.0;
// A plate point or a room pixel is predicted when at least this fraction of the views that see it
// (and at least kMinAgreeing of them) agree on its colour: a plate point near the object is hidden
// behind it from up to about half the ring.
constexpr double kMinAgreeingFraction = 0.4;
constexpr int kMinAgreeing = 3;
// Fewer views than this (2 x kMinAgreeing) from one standing camera cannot predict a background: the
// colour model is used.
constexpr int kMinViews = 2 * kMinAgreeing;
// The plate is assumed to reach this multiple of the region's radius at least (its prediction grid);
// rays that meet the plate's plane farther out use the room's prediction.
constexpr double kPlateRadiusOverRegion = 1.5;
// Plate points this far outside the region's disc (relative) train the plate's colour density.
constexpr double kPlateTrainingFrom = 1.03;

// A colour is common in a kind of background when its smoothed count reaches this fraction of the
// densest colour's: the plate's few colours pass (a dark plate, a white ring, black tags), the greys
// that edges between them blend do not.
constexpr double kCommonFraction = 0.1;
// The plate's colours are binned finer than the room's: the object's own colour under its footprint
// must be told from the plate's next to it (a light grey object against the white ring: 25 levels).
constexpr int kPlateLevelsPerBin = 8;
// The prediction's slack on the plate's texture: grid points (8 mm) around a texture edge.
constexpr int kPlateSlackPoints = 4;
// The rim around what a prediction does not explain in which a plate-coloured pixel is background:
// JPEG's 8 x 8 blocks spread an edge's ringing up to 7 px. Measured on the recorded JPEG session
// (calibrated cameras): genus 6 without the rim, 3 with 3 px, 1 (the truth's) with 6 px; on the
// suite's flat patches it costs silhouette IoU 0.02 - 0.05 (plate-coloured patches at the outline).
constexpr int kPeelPx = 6;

struct Mode {
  cv::Vec3b colour;
  int count = 0;  // samples that agree with it
  int seen = 0;   // samples in all
};

// Two colours agree when no channel differs by more than `levels`.
bool Agree(const cv::Vec3b& a, const cv::Vec3b& b, int levels) {
  return std::abs(a[0] - b[0]) <= levels && std::abs(a[1] - b[1]) <= levels && std::abs(a[2] - b[2]) <= levels;
}

// The mode of n colour samples (those with valid[k]).
Mode ColourMode(const cv::Vec3b* s, const uint8_t* valid, int n, int agree_levels) {
  Mode m;
  for (int k = 0; k < n; ++k) m.seen += valid[k] != 0;
  int best = -1;
  for (int k = 0; k < n; ++k) {
    if (!valid[k]) continue;
    int c = 0;
    for (int l = 0; l < n; ++l) c += valid[l] && Agree(s[k], s[l], agree_levels);
    if (c > m.count) {
      m.count = c;
      best = k;
    }
  }
  if (best < 0) return m;
  int sum[3] = {0, 0, 0};
  for (int l = 0; l < n; ++l)
    if (valid[l] && Agree(s[best], s[l], agree_levels))
      for (int c = 0; c < 3; ++c) sum[c] += s[l][c];
  for (int c = 0; c < 3; ++c) m.colour[c] = static_cast<uint8_t>((sum[c] + m.count / 2) / m.count);
  return m;
}

// The agreement tolerance for these views: the robust spread of the difference between consecutive
// views of one camera at pixels outside the region (the room, and the plate where it is uniform).
int MeasureAgreeLevels(const std::vector<CalibratedView>& views, const std::vector<cv::Mat>& regions,
                       const std::vector<int>& group) {
  std::vector<int> diff;
  for (std::size_t k = 0; k + 1 < views.size(); ++k) {
    if (group[k] != group[k + 1]) continue;
    const cv::Mat& a = views[k].image;
    const cv::Mat& b = views[k + 1].image;
    for (int y = 0; y < a.rows; y += 4)
      for (int x = 0; x < a.cols; x += 4) {
        if (regions[k].at<uint8_t>(y, x) || regions[k + 1].at<uint8_t>(y, x)) continue;
        for (int c = 0; c < 3; ++c) diff.push_back(std::abs(a.at<cv::Vec3b>(y, x)[c] - b.at<cv::Vec3b>(y, x)[c]));
      }
  }
  if (diff.size() < 1000) return kMinAgreeLevels;
  auto mid = diff.begin() + static_cast<long>(diff.size() / 2);
  std::nth_element(diff.begin(), mid, diff.end());
  // The difference of two frames: MAD -> sigma (1.4826), at least one level of quantisation.
  const double sigma = std::max(1.0, 1.4826 * *mid);
  return std::max(kMinAgreeLevels, static_cast<int>(std::ceil(kNoiseSigmas * sigma)));
}

bool Agreed(const Mode& m) {
  return m.count >= kMinAgreeing && m.count >= kMinAgreeingFraction * m.seen;
}

cv::Vec3b Bilinear(const cv::Mat& img, double x, double y) {
  const int x0 = std::clamp(static_cast<int>(std::floor(x)), 0, img.cols - 2);
  const int y0 = std::clamp(static_cast<int>(std::floor(y)), 0, img.rows - 2);
  const double fx = std::clamp(x - x0, 0.0, 1.0), fy = std::clamp(y - y0, 0.0, 1.0);
  const auto& a = img.at<cv::Vec3b>(y0, x0);
  const auto& b = img.at<cv::Vec3b>(y0, x0 + 1);
  const auto& c = img.at<cv::Vec3b>(y0 + 1, x0);
  const auto& d = img.at<cv::Vec3b>(y0 + 1, x0 + 1);
  cv::Vec3b r;
  for (int k = 0; k < 3; ++k)
    r[k] = static_cast<uint8_t>(std::lround((1 - fy) * ((1 - fx) * a[k] + fx * b[k]) + fy * ((1 - fx) * c[k] + fx * d[k])));
  return r;
}

// The plate's prediction: a square grid of points on the table's plane z = 0.
struct PlateGrid {
  double step_m = 0, extent_m = 0;  // the grid spans [-extent, extent]^2
  int n = 0;                        // points per side
  std::vector<cv::Vec3b> colour;
  std::vector<uint8_t> predicted;
  ColourDensity colours{kPlateLevelsPerBin};  // the plate's colours outside the region's disc
  bool colours_known = false;
  std::vector<uint8_t> textured;  // the colour changes within kPlateSlackPoints (an edge of the texture)
  // The point nearest to (x, y), or -1 off the grid.
  long Index(double x, double y) const {
    const long ix = std::lround((x + extent_m) / step_m), iy = std::lround((y + extent_m) / step_m);
    if (ix < 0 || iy < 0 || ix >= n || iy >= n) return -1;
    return iy * n + ix;
  }
};

PlateGrid PredictPlate(const std::vector<CalibratedView>& views, double region_radius_m, int agree_levels, int threads) {
  PlateGrid g;
  g.extent_m = kPlateRadiusOverRegion * region_radius_m;
  // About 1.5 image pixels per grid step at the default rig's far side; finer adds nothing.
  g.step_m = region_radius_m / 110;
  g.n = static_cast<int>(std::ceil(2 * g.extent_m / g.step_m)) + 1;
  const std::size_t points = static_cast<std::size_t>(g.n) * static_cast<std::size_t>(g.n);
  g.colour.assign(points, cv::Vec3b(0, 0, 0));
  g.predicted.assign(points, 0);
  const int nv = static_cast<int>(views.size());
  std::vector<Eigen::Isometry3d> camera_from_table(views.size());
  for (std::size_t j = 0; j < views.size(); ++j) camera_from_table[j] = views[j].table_from_camera.inverse();
  ParallelFor(threads, g.n, [&](int iy) {
    std::vector<cv::Vec3b> s(views.size());
    std::vector<uint8_t> valid(views.size());
    for (int ix = 0; ix < g.n; ++ix) {
      const double x = -g.extent_m + ix * g.step_m, y = -g.extent_m + iy * g.step_m;
      if (std::hypot(x, y) > g.extent_m) continue;
      for (int j = 0; j < nv; ++j) {
        const auto& v = views[static_cast<std::size_t>(j)];
        valid[static_cast<std::size_t>(j)] = 0;
        const Eigen::Vector3d q = camera_from_table[static_cast<std::size_t>(j)] * Eigen::Vector3d(x, y, 0);
        if (q.z() < 1e-3) continue;
        const auto px = v.camera.Project(q);
        if (!px || !v.camera.InImage(*px)) continue;
        s[static_cast<std::size_t>(j)] = Bilinear(v.image, px->x(), px->y());
        valid[static_cast<std::size_t>(j)] = 1;
      }
      const Mode m = ColourMode(s.data(), valid.data(), nv, agree_levels);
      const std::size_t i = static_cast<std::size_t>(iy) * static_cast<std::size_t>(g.n) + static_cast<std::size_t>(ix);
      if (Agreed(m)) {
        g.colour[i] = m.colour;
        g.predicted[i] = 1;
      }
    }
  });
  return g;
}

// Points whose neighbourhood (kPlateSlackPoints) holds colours further apart than the agreement
// tolerance: there the prediction can land a pixel or two off in a view (two calibrated poses and a
// resampling lie between the views that made it and the view that uses it).
void MarkTextured(PlateGrid& g, int agree_levels) {
  g.textured.assign(g.colour.size(), 0);
  for (int iy = 0; iy < g.n; ++iy)
    for (int ix = 0; ix < g.n; ++ix) {
      int lo[3] = {255, 255, 255}, hi[3] = {0, 0, 0};
      for (int dy = -kPlateSlackPoints; dy <= kPlateSlackPoints; ++dy)
        for (int dx = -kPlateSlackPoints; dx <= kPlateSlackPoints; ++dx) {
          const int qx = ix + dx, qy = iy + dy;
          if (qx < 0 || qy < 0 || qx >= g.n || qy >= g.n) continue;
          const std::size_t q = static_cast<std::size_t>(qy) * static_cast<std::size_t>(g.n) + static_cast<std::size_t>(qx);
          if (!g.predicted[q]) continue;
          for (int c = 0; c < 3; ++c) {
            lo[c] = std::min(lo[c], static_cast<int>(g.colour[q][c]));
            hi[c] = std::max(hi[c], static_cast<int>(g.colour[q][c]));
          }
        }
      const int range = std::max({hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]});
      g.textured[static_cast<std::size_t>(iy) * static_cast<std::size_t>(g.n) + static_cast<std::size_t>(ix)] =
          range > agree_levels;
    }
}

// The plate under and next to the object: a point inside the region's disc whose agreed colour is not
// common among the plate's colours outside the disc is taken for the object seen in most views (an
// object that looks the same from every direction), and is, with the points no views agree on,
// filled in from the predicted points around it (the plate continues under the object).
void CompletePlate(PlateGrid& g, double region_radius_m, double common_fraction, int agree_levels) {
  ColourDensity& outside = g.colours;
  for (int iy = 0; iy < g.n; ++iy)
    for (int ix = 0; ix < g.n; ++ix) {
      const std::size_t i = static_cast<std::size_t>(iy) * static_cast<std::size_t>(g.n) + static_cast<std::size_t>(ix);
      const double r = std::hypot(-g.extent_m + ix * g.step_m, -g.extent_m + iy * g.step_m);
      if (g.predicted[i] && r > kPlateTrainingFrom * region_radius_m) outside.Add(g.colour[i]);
    }
  if (outside.Empty()) {  // nothing to learn from: keep what the views agree on
    MarkTextured(g, agree_levels);
    return;
  }
  outside.Finish(common_fraction);
  g.colours_known = true;
  cv::Mat colour(g.n, g.n, CV_8UC3, g.colour.data()), missing(g.n, g.n, CV_8UC1, cv::Scalar(0));
  for (int iy = 0; iy < g.n; ++iy)
    for (int ix = 0; ix < g.n; ++ix) {
      const std::size_t i = static_cast<std::size_t>(iy) * static_cast<std::size_t>(g.n) + static_cast<std::size_t>(ix);
      const double r = std::hypot(-g.extent_m + ix * g.step_m, -g.extent_m + iy * g.step_m);
      if (r <= kPlateTrainingFrom * region_radius_m && g.predicted[i] && !outside.Common(g.colour[i])) g.predicted[i] = 0;
      if (!g.predicted[i]) missing.at<uint8_t>(iy, ix) = 255;
    }
  cv::Mat filled;
  cv::inpaint(colour, missing, filled, 3, cv::INPAINT_TELEA);
  for (int iy = 0; iy < g.n; ++iy)
    for (int ix = 0; ix < g.n; ++ix) {
      const std::size_t i = static_cast<std::size_t>(iy) * static_cast<std::size_t>(g.n) + static_cast<std::size_t>(ix);
      const double r = std::hypot(-g.extent_m + ix * g.step_m, -g.extent_m + iy * g.step_m);
      if (!g.predicted[i] && r <= g.extent_m) {
        g.colour[i] = filled.at<cv::Vec3b>(iy, ix);
        g.predicted[i] = 1;
      }
    }
  MarkTextured(g, agree_levels);
}

// Views taken by the same camera standing still in the room (the table turns under it): same
// intrinsics (distortion included) and the same distance from the axis and height (to 5 mm).
std::vector<int> CameraGroups(const std::vector<CalibratedView>& views) {
  std::map<std::array<long, 12>, int> ids;
  std::vector<int> group(views.size());
  for (std::size_t i = 0; i < views.size(); ++i) {
    const auto& v = views[i];
    const auto& K = v.camera;
    const Eigen::Vector3d c = v.table_from_camera.translation();
    const std::array<long, 12> key = {std::lround(K.fx_px * 10), std::lround(K.fy_px * 10), std::lround(K.cx_px * 10),
                                      std::lround(K.cy_px * 10), K.width_px, K.height_px,
                                      std::lround(K.k1 * 1e4), std::lround(K.k2 * 1e4), std::lround(K.p1 * 1e5),
                                      std::lround(K.p2 * 1e5), std::lround(std::hypot(c.x(), c.y()) / 0.005),
                                      std::lround(c.z() / 0.005)};
    const auto it = ids.emplace(key, static_cast<int>(ids.size())).first;
    group[i] = it->second;
  }
  return group;
}

}  // namespace

std::vector<cv::Mat> PredictedBackgroundSilhouettes(const std::vector<CalibratedView>& views, const SilhouetteOptions& o,
                                                    int threads) {
  const int nv = static_cast<int>(views.size());
  const std::vector<int> group = CameraGroups(views);
  int largest_group = 0;
  for (const int g : group) largest_group = std::max(largest_group, static_cast<int>(std::count(group.begin(), group.end(), g)));
  if (largest_group < kMinViews) {
    // Too few views of one standing camera (too few views, or a camera that moves around the object
    // instead of a table turning under it): every room pixel of the region would be object.
    spdlog::warn("predicted background: at most {} view(s) from one camera position, at least {} needed (a turntable "
                 "scan); using the colour model instead",
                 largest_group, kMinViews);
    SilhouetteOptions colour_model = o;
    colour_model.method = SilhouetteMethod::kColourModel;
    return ComputeSilhouettes(views, colour_model, threads);
  }
  std::vector<cv::Mat> regions(views.size());
  ParallelFor(threads, nv, [&](int i) { regions[static_cast<std::size_t>(i)] = ObjectRegionMask(views[static_cast<std::size_t>(i)], o); });
  const int agree_levels = MeasureAgreeLevels(views, regions, group);
  PlateGrid plate = PredictPlate(views, o.region_radius_m, agree_levels, threads);
  CompletePlate(plate, o.region_radius_m, kCommonFraction, agree_levels);
  const int groups = 1 + *std::max_element(group.begin(), group.end());
  spdlog::info("predicted background: views agree within {} levels; {} camera position(s)", agree_levels, groups);

  // The room's prediction per camera: per pixel, the mode over that camera's views.
  std::vector<cv::Mat> room(static_cast<std::size_t>(groups)), room_ok(static_cast<std::size_t>(groups));
  for (int gi = 0; gi < groups; ++gi) {
    std::vector<const CalibratedView*> members;
    for (int i = 0; i < nv; ++i)
      if (group[static_cast<std::size_t>(i)] == gi) members.push_back(&views[static_cast<std::size_t>(i)]);
    const cv::Size size = members.front()->image.size();
    cv::Mat& col = room[static_cast<std::size_t>(gi)];
    cv::Mat& ok = room_ok[static_cast<std::size_t>(gi)];
    col = cv::Mat(size, CV_8UC3, cv::Scalar::all(0));
    ok = cv::Mat(size, CV_8UC1, cv::Scalar(0));
    if (static_cast<int>(members.size()) < kMinViews) continue;  // too few views of one standing camera
    const int nm = static_cast<int>(members.size());
    ParallelFor(threads, size.height, [&](int y) {
      std::vector<cv::Vec3b> s(members.size());
      std::vector<uint8_t> valid(members.size(), 1);
      for (int x = 0; x < size.width; ++x) {
        for (int k = 0; k < nm; ++k) s[static_cast<std::size_t>(k)] = members[static_cast<std::size_t>(k)]->image.at<cv::Vec3b>(y, x);
        const Mode m = ColourMode(s.data(), valid.data(), nm, agree_levels);
        if (!Agreed(m)) continue;
        col.at<cv::Vec3b>(y, x) = m.colour;
        ok.at<uint8_t>(y, x) = 255;
      }
    });
  }

  // Each pixel's prediction: the plate's where its ray meets the plate's plane within the grid, else
  // the room's (kn: 0 none, 1 plate, 2 room). The room's colours outside the region are what a room
  // prediction inside it must look like.
  std::vector<cv::Mat> predicted(views.size()), known(views.size()), grid_index(views.size());
  std::vector<ColourDensity> room_density(views.size());
  // Each pixel's ray in the camera frame, once per camera (a group shares its intrinsics).
  std::vector<cv::Mat> rays(static_cast<std::size_t>(groups));
  for (int gi = 0; gi < groups; ++gi) {
    const auto* v = &views[static_cast<std::size_t>(std::find(group.begin(), group.end(), gi) - group.begin())];
    cv::Mat& r = rays[static_cast<std::size_t>(gi)];
    r.create(v->image.size(), CV_64FC3);
    ParallelFor(threads, r.rows, [&](int y) {
      auto* d = r.ptr<cv::Vec3d>(y);
      for (int x = 0; x < r.cols; ++x) {
        const Eigen::Vector3d u = v->camera.Unproject(Eigen::Vector2d(x, y));
        d[x] = cv::Vec3d(u.x(), u.y(), u.z());
      }
    });
  }
  ParallelFor(threads, nv, [&](int i) {
    const auto& v = views[static_cast<std::size_t>(i)];
    const cv::Mat& region = regions[static_cast<std::size_t>(i)];
    const cv::Mat& rc = room[static_cast<std::size_t>(group[static_cast<std::size_t>(i)])];
    const cv::Mat& rk = room_ok[static_cast<std::size_t>(group[static_cast<std::size_t>(i)])];
    cv::Mat pred(v.image.size(), CV_8UC3, cv::Scalar::all(0)), kn(v.image.size(), CV_8UC1, cv::Scalar(0));
    cv::Mat gidx(v.image.size(), CV_32SC1, cv::Scalar(-1));
    const cv::Mat& ray = rays[static_cast<std::size_t>(group[static_cast<std::size_t>(i)])];
    const Eigen::Matrix3d R = v.table_from_camera.linear();
    const Eigen::Vector3d c = v.table_from_camera.translation();
    for (int y = 0; y < v.image.rows; ++y) {
      auto* P = pred.ptr<cv::Vec3b>(y);
      auto* K = kn.ptr<uint8_t>(y);
      auto* G = gidx.ptr<int>(y);
      for (int x = 0; x < v.image.cols; ++x) {
        const cv::Vec3d& u = ray.at<cv::Vec3d>(y, x);
        const Eigen::Vector3d d = R * Eigen::Vector3d(u[0], u[1], u[2]);
        long gi = -1;
        if (d.z() < -1e-9) {
          const Eigen::Vector3d X = c + (-c.z() / d.z()) * d;
          if (std::hypot(X.x(), X.y()) <= plate.extent_m) gi = plate.Index(X.x(), X.y());
        }
        if (gi >= 0) {
          if (plate.predicted[static_cast<std::size_t>(gi)]) {
            P[x] = plate.colour[static_cast<std::size_t>(gi)];
            K[x] = 1;
            G[x] = static_cast<int>(gi);
          }
        } else if (rk.at<uint8_t>(y, x)) {
          P[x] = rc.at<cv::Vec3b>(y, x);
          K[x] = 2;
          if (!region.at<uint8_t>(y, x)) room_density[static_cast<std::size_t>(i)].Add(P[x]);
        }
      }
    }
    predicted[static_cast<std::size_t>(i)] = pred;
    known[static_cast<std::size_t>(i)] = kn;
    grid_index[static_cast<std::size_t>(i)] = gidx;
  });
  ColourDensity room_common;
  for (const auto& d : room_density) room_common.Add(d);
  const bool room_trained = !room_common.Empty();
  if (room_trained) room_common.Finish(kCommonFraction);

  // In every view, the pixels their prediction does not explain; inside the region they are object.
  std::vector<cv::Mat> masks(views.size());
  ParallelFor(threads, nv, [&](int i) {
    const auto& v = views[static_cast<std::size_t>(i)];
    const cv::Mat& region = regions[static_cast<std::size_t>(i)];
    cv::Mat& pred = predicted[static_cast<std::size_t>(i)];
    cv::Mat& kn = known[static_cast<std::size_t>(i)];
    // Inside the region a room prediction stands only when its colour is common in the room seen
    // outside it (the plate's were checked on the grid).
    for (int y = 0; y < v.image.rows; ++y)
      for (int x = 0; x < v.image.cols; ++x) {
        uint8_t& k = kn.at<uint8_t>(y, x);
        if (k == 2 && region.at<uint8_t>(y, x) && !(room_trained && room_common.Common(pred.at<cv::Vec3b>(y, x)))) k = 0;
      }
    // Noise and gain are measured on the predicted pixels outside the region.
    const cv::Mat unmeasured = region | (kn == 0);
    v.image.copyTo(pred, kn == 0);  // no prediction: no difference (decided below)
    cv::Mat m = BackgroundDifference(v.image, pred, unmeasured, o);
    m |= kn == 0;
    // Where the prediction can be off, a plate pixel it does not explain but whose colour is one of the
    // plate's is background: on the plate's texture (the ring's tags), where the prediction can land a
    // pixel or two off, and in a rim of kPeelPx around what stays unexplained (an edge blurred or
    // ringing after JPEG compression spills the object's contrast onto the plate next to it).
    const cv::Mat& gidx = grid_index[static_cast<std::size_t>(i)];
    auto plate_coloured = [&](int x, int y) {
      const int gi = gidx.at<int>(y, x);
      return gi >= 0 && plate.colours.Common(v.image.at<cv::Vec3b>(y, x)) ? gi : -1;
    };
    if (plate.colours_known) {
      for (int y = 0; y < m.rows; ++y)
        for (int x = 0; x < m.cols; ++x) {
          if (!m.at<uint8_t>(y, x)) continue;
          const int gi = plate_coloured(x, y);
          if (gi >= 0 && plate.textured[static_cast<std::size_t>(gi)]) m.at<uint8_t>(y, x) = 0;
        }
      const cv::Mat cross = cv::getStructuringElement(cv::MORPH_CROSS, cv::Size(3, 3));
      for (int k = 0; k < kPeelPx; ++k) {
        cv::Mat inner;
        cv::erode(m, inner, cross);
        const cv::Mat rim = m & ~inner;
        for (int y = 0; y < m.rows; ++y)
          for (int x = 0; x < m.cols; ++x)
            if (rim.at<uint8_t>(y, x) && plate_coloured(x, y) >= 0) m.at<uint8_t>(y, x) = 0;
      }
    }
    m &= region;
    CleanMask(m, o);
    masks[static_cast<std::size_t>(i)] = m;
  });
  return masks;
}

}  // namespace ngarig::planner::detail
