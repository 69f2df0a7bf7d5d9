// planner/reconstruction_observed: the evaluation's observed-surface figures (DTU-style observability)
// and the truth error map, on boxes whose visibility is known exactly: cameras on a ring above the
// plate see every box's top, each side only from the cameras in front of it, and never the bottom.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <numbers>

#include "ngarig/planner/mesh.h"
#include "ngarig/planner/mesh_preview.h"
#include "ngarig/planner/reconstruction_eval.h"
#include "ngarig/planner/reconstruction_options.h"

namespace ngarig::planner {
namespace {

// An axis-aligned box, faces counter-clockwise seen from outside.
TriangleMesh Box(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) {
  TriangleMesh m;
  for (int k = 0; k < 8; ++k) m.vertices.emplace_back(k & 1 ? hi.x() : lo.x(), k & 2 ? hi.y() : lo.y(), k & 4 ? hi.z() : lo.z());
  const int q[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4}, {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
  for (const auto& f : q) {
    m.faces.emplace_back(f[0], f[1], f[2]);
    m.faces.emplace_back(f[0], f[2], f[3]);
  }
  return m;
}

TriangleMesh Join(const TriangleMesh& a, const TriangleMesh& b) {
  TriangleMesh m = a;
  const int n = static_cast<int>(a.vertices.size());
  m.vertices.insert(m.vertices.end(), b.vertices.begin(), b.vertices.end());
  for (const auto& f : b.faces) m.faces.emplace_back(f + Eigen::Vector3i::Constant(n));
  return m;
}

// `count` cameras on a ring of radius 0.7 m at 38 degrees elevation, looking at (0, 0, 0.05).
std::vector<ObservingCamera> Ring(int count, double first_deg) {
  std::vector<ObservingCamera> cams;
  for (int i = 0; i < count; ++i) {
    const double a = (first_deg + 360.0 * i / count) * std::numbers::pi / 180, e = 38 * std::numbers::pi / 180;
    ObservingCamera c;
    c.camera.fx_px = c.camera.fy_px = 565;
    const Eigen::Vector3d eye(0.7 * std::cos(e) * std::cos(a), 0.7 * std::cos(e) * std::sin(a), 0.05 + 0.7 * std::sin(e));
    c.table_from_camera = LookAt(eye, Eigen::Vector3d(0, 0, 0.05));
    cams.push_back(c);
  }
  return cams;
}

const TriangleMesh kCube = Box(Eigen::Vector3d(-0.05, -0.05, 0), Eigen::Vector3d(0.05, 0.05, 0.1));

TEST(ReconstructionObserved, FourCamerasSeeTheTopTwiceOrMoreAndEachSideOnce) {
  // Cameras facing the four sides head on: each side is seen by one camera, the top by all four,
  // the bottom by none. Observed (>= 2 views) = the top = 1/6 of the area; >= 1 view = 5/6.
  const auto cams = Ring(4, 0);
  const Evaluation e = EvaluateAgainstTruth(kCube, kCube, cams);
  ASSERT_TRUE(e.observed_measured);
  EXPECT_EQ(e.observed_min_views, 2);
  EXPECT_NEAR(e.observed_fraction, 1.0 / 6, 0.01);
  EvaluationOptions one;
  one.observed_min_views = 1;
  EXPECT_NEAR(EvaluateAgainstTruth(kCube, kCube, cams, one).observed_fraction, 5.0 / 6, 0.01);
  // The same mesh: everything observed is complete and exact.
  EXPECT_DOUBLE_EQ(e.observed_completeness, 1.0);
  EXPECT_LT(e.observed_accuracy_p90_m, 1e-9);
  // Without cameras nothing is measured on the observed surface.
  EXPECT_FALSE(EvaluateAgainstTruth(kCube, kCube).observed_measured);
}

TEST(ReconstructionObserved, CountsCamerasPerPointWithFacingImageAndOcclusion) {
  const auto cams = Ring(8, 0);  // at 0, 45, ..., 315 degrees
  const std::vector<Eigen::Vector3d> pts = {{0, 0, 0.1}, {0.05, 0, 0.05}, {0, 0, 0}};
  const std::vector<Eigen::Vector3d> nrm = {{0, 0, 1}, {1, 0, 0}, {0, 0, -1}};
  // Top: all 8; the +x side: the cameras at -45, 0, 45 (90 degrees sees it edge on: not counted);
  // the bottom: none.
  EXPECT_EQ(CamerasSeeing(pts, nrm, kCube, cams), (std::vector<int>{8, 3, 0}));
  // A slab standing between the cube and the cameras at 0 and 45 degrees (it reaches from y = -0.02
  // to 0.2) hides the +x side and the top's centre from both; the camera at -45 degrees still sees them.
  const TriangleMesh scene = Join(kCube, Box(Eigen::Vector3d(0.15, -0.02, 0.0), Eigen::Vector3d(0.17, 0.2, 0.3)));
  const auto seen = CamerasSeeing(pts, nrm, scene, cams);
  EXPECT_EQ(seen[1], 1);
  EXPECT_EQ(seen[0], 6);
  // A point outside every image is seen by no camera.
  auto narrow = Ring(4, 0);
  for (auto& c : narrow) c.camera.fx_px = c.camera.fy_px = 20000;  // a tiny field of view around the target
  EXPECT_EQ(CamerasSeeing({{0.05, 0.049, 0.099}}, {{0, 0, 1}}, kCube, narrow), (std::vector<int>{0}));
  EXPECT_THROW(CamerasSeeing(pts, {{0, 0, 1}}, kCube, cams), InputError);
}

TEST(ReconstructionObserved, ExcessOnAnUnseenFaceLeavesTheObservedFiguresAlone) {
  // The reconstruction is 5 mm too low at the bottom (below the plate, where no camera looks) and
  // exact elsewhere: the whole-surface figures see the error, the observed ones do not.
  const auto cams = Ring(8, 22.5);
  const TriangleMesh rec = Box(Eigen::Vector3d(-0.05, -0.05, -0.005), Eigen::Vector3d(0.05, 0.05, 0.1));
  const Evaluation e = EvaluateAgainstTruth(rec, kCube, cams);
  EXPECT_NEAR(e.observed_fraction, 5.0 / 6, 0.01);
  EXPECT_DOUBLE_EQ(e.observed_completeness, 1.0);
  EXPECT_LT(e.completeness, 0.9);  // the bottom (1/6) is 5 mm away
  EXPECT_LT(e.observed_accuracy_p90_m, 1e-6);
  // An error on the top, which every camera sees, counts in both.
  const TriangleMesh high = Box(Eigen::Vector3d(-0.05, -0.05, 0), Eigen::Vector3d(0.05, 0.05, 0.105));
  const Evaluation h = EvaluateAgainstTruth(high, kCube, cams);
  EXPECT_NEAR(h.observed_completeness, 1 - (1.0 / 6) / (5.0 / 6), 0.02);  // the top is 1/5 of the observed area
  EXPECT_NEAR(h.completeness, 5.0 / 6, 0.02);
}

// Each triangle split in four, `levels` times (vertices not shared: each keeps its face's normal).
TriangleMesh Subdivide(const TriangleMesh& m, int levels) {
  std::vector<std::array<Eigen::Vector3d, 3>> tris;
  for (const auto& f : m.faces) tris.push_back({m.vertices[f[0]], m.vertices[f[1]], m.vertices[f[2]]});
  for (int l = 0; l < levels; ++l) {
    std::vector<std::array<Eigen::Vector3d, 3>> next;
    for (const auto& t : tris) {
      const Eigen::Vector3d a = (t[0] + t[1]) / 2, b = (t[1] + t[2]) / 2, c = (t[2] + t[0]) / 2;
      next.push_back({t[0], a, c});
      next.push_back({a, t[1], b});
      next.push_back({c, b, t[2]});
      next.push_back({a, b, c});
    }
    tris = std::move(next);
  }
  TriangleMesh out;
  for (const auto& t : tris) {
    const int n = static_cast<int>(out.vertices.size());
    out.vertices.insert(out.vertices.end(), t.begin(), t.end());
    out.faces.emplace_back(n, n + 1, n + 2);
  }
  return out;
}

TEST(ReconstructionObserved, ErrorMapColoursByDistanceAndMarksUnobservedParts) {
  const auto cams = Ring(8, 22.5);
  const TriangleMesh truth = Subdivide(kCube, 3);
  // The reconstruction's top 8 mm too high; sides and bottom exact.
  const TriangleMesh high = Box(Eigen::Vector3d(-0.05, -0.05, 0), Eigen::Vector3d(0.05, 0.05, 0.108));
  const TriangleMesh map = TruthErrorMap(high, truth, cams);
  ASSERT_TRUE(map.HasColors());
  ASSERT_EQ(map.vertices.size(), truth.vertices.size());
  int red = 0, blue = 0, green = 0;
  for (std::size_t i = 0; i < map.vertices.size(); ++i) {
    const Eigen::Vector3d& p = map.vertices[i];
    const Eigen::Vector3f c = map.colors[i];
    const bool interior_xy = std::abs(p.x()) < 0.0499 && std::abs(p.y()) < 0.0499;
    if (interior_xy && p.z() > 0.0999) {  // top: 8 mm off (>= 3 x 2 mm): red
      EXPECT_FLOAT_EQ(c.x(), 1.0f) << i;
      EXPECT_FLOAT_EQ(c.y(), 0.0f) << i;
      ++red;
    } else if (interior_xy && p.z() < 1e-4) {  // bottom: no camera sees it
      EXPECT_GT(c.z(), c.x()) << i;
      EXPECT_GT(c.z(), c.y()) << i;
      ++blue;
    } else if (p.z() > 0.001 && p.z() < 0.099 && !interior_xy) {  // sides: on the reconstruction
      EXPECT_GT(c.y(), c.x()) << i;
      EXPECT_GT(c.y(), c.z()) << i;
      ++green;
    }
  }
  EXPECT_GT(red, 20);
  EXPECT_GT(blue, 20);
  EXPECT_GT(green, 80);
  // Cameras that look away from the cube see nothing of it: every vertex unobserved.
  auto away = Ring(4, 0);
  for (auto& c : away)
    c.table_from_camera = LookAt(c.table_from_camera.translation() - Eigen::Vector3d(0, 0, 2.0), Eigen::Vector3d(0, 0, -3.0));
  for (const auto& c : TruthErrorMap(high, truth, away).colors) EXPECT_GT(c.z(), c.x());
}

}  // namespace
}  // namespace ngarig::planner
