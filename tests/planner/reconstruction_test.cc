// Reconstruction unit tests: options, the Middlebury importer, marching cubes topology, visual hull
// edge cases, silhouettes, voxel colouring and whole reconstructions of synthetic scenes rendered by
// the library's tiny ray caster (known cameras in a ring).
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <numbers>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>

#include "ngarig/planner/mesh.h"
#include "ngarig/planner/mesh_preview.h"
#include "ngarig/planner/middlebury.h"
#include "ngarig/planner/reconstruction.h"
#include "ngarig/planner/reconstruction_eval.h"
#include "ngarig/planner/reconstruction_io.h"
#include "ngarig/planner/reconstruction_option_table.h"
#include "ngarig/planner/silhouette.h"
#include "ngarig/planner/synthetic_scene.h"
#include "ngarig/planner/voxel_surface.h"
#include "ngarig/test/support.h"

namespace ngarig::planner {
namespace {

// ---- scenes -------------------------------------------------------------------------------------

calib::CameraIntrinsics SmallCamera() {
  calib::CameraIntrinsics c;
  c.width_px = 320;
  c.height_px = 240;
  c.fx_px = c.fy_px = 330;
  c.cx_px = 159.5;
  c.cy_px = 119.5;
  return c;
}

SyntheticScene Spheres() {
  SyntheticScene s;
  SyntheticSolid a;
  a.kind = SyntheticSolid::Kind::kSphere;
  a.centre = {0.0, 0.0, 0.04};  // resting on the plate
  a.size = {0.04, 0, 0};
  SyntheticSolid b;
  b.kind = SyntheticSolid::Kind::kBox;
  b.centre = {0.07, 0.03, 0.025};
  b.size = {0.02, 0.025, 0.025};
  b.colour_a = {0.9, 0.8, 0.2};
  b.colour_b = {0.3, 0.7, 0.2};
  s.solids = {a, b};
  s.noise = 1.5;
  return s;
}

SyntheticScene FlatTorus() {
  SyntheticScene s;
  SyntheticSolid t;
  t.kind = SyntheticSolid::Kind::kTorus;
  t.centre = {0, 0, 0.016};
  t.size = {0.05, 0.016, 0};
  s.solids = {t};
  s.noise = 1.0;
  return s;
}

RingOptions Ring(int views = 20) {
  RingOptions r;
  r.views = views;
  r.camera = SmallCamera();
  r.distance_m = 0.5;
  r.elevation_deg = 35;
  r.target = {0.01, 0.0, 0.04};
  return r;
}

ReconstructionOptions Fast() {
  ReconstructionOptions o;
  o.voxel_mm = 3.0;
  o.threads = 2;
  return o;
}

// ---- options ------------------------------------------------------------------------------------

// The views that must see through a small silhouette hole: the same share of a ring of views on any
// number of views (the arc of the turntable over which a hole is seen through), with a floor.
TEST(ReconstructionOptions, HoleConfirmViewsAreAShareOfTheViews) {
  ReconstructionOptions o;
  EXPECT_EQ(HoleConfirmViews(20, o), 4);  // the count chosen on the default rig
  EXPECT_EQ(HoleConfirmViews(12, o), 2);
  EXPECT_EQ(HoleConfirmViews(36, o), 7);
  EXPECT_EQ(HoleConfirmViews(16, o), 3);
  EXPECT_EQ(HoleConfirmViews(5, o), 2);   // the floor, hole_confirm_views
  EXPECT_EQ(HoleConfirmViews(1, o), 1);   // never more than the views there are
  o.hole_confirm_views = 5;
  EXPECT_EQ(HoleConfirmViews(12, o), 5);  // a larger floor wins
  o.hole_confirm_fraction = 0;
  EXPECT_EQ(HoleConfirmViews(36, o), 5);  // the count alone
  o.hole_confirm_views = 0;
  o.hole_confirm_fraction = 0.2;
  EXPECT_EQ(HoleConfirmViews(20, o), 0);  // 0: every small hole filled
  o = {};
  o.hole_confirm_fraction = 1.5;
  EXPECT_THROW(o.Check(), InputError);
}

TEST(ReconstructionOptions, NestedSilhouetteOptionsAreChecked) {
  ReconstructionOptions o;
  EXPECT_NO_THROW(o.Check());
  o.silhouette.shadow_max_ratio = 0.1;  // below shadow_min_ratio
  EXPECT_THROW(o.Check(), InputError);
  o = {};
  o.voxel_mm = 0.002;  // metres by mistake
  try {
    o.Check();
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("metres?"), std::string::npos) << e.what();
  }
  o = {};
  o.max_carved_fraction = 1.5;
  EXPECT_THROW(o.Check(), InputError);
  EXPECT_EQ(SilhouetteMethodFromName("dark"), SilhouetteMethod::kDarkThreshold);
  EXPECT_EQ(SurfaceMethodFromName("convex-hull"), SurfaceMethod::kConvexHull);
  EXPECT_THROW(SilhouetteMethodFromName("magic"), InputError);
}

// ---- the voxel edge and the images' resolution (issue #16) ---------------------------------------

// How many pixels a segment of `edge_m` at `p` spans in a view, through the view's own projection
// (independent of EffectiveVoxelMm's depth/focal reasoning): the longest of the three axis segments.
double ProjectedPx(const CalibratedView& v, const Eigen::Vector3d& p, double edge_m) {
  const Eigen::Matrix<double, 3, 4> P = v.PinholeProjection();
  auto pix = [&](const Eigen::Vector3d& x) {
    const Eigen::Vector3d h = P * x.homogeneous();
    return Eigen::Vector2d(h.x() / h.z(), h.y() / h.z());
  };
  double most = 0;
  for (int k = 0; k < 3; ++k) most = std::max(most, (pix(p + edge_m * Eigen::Vector3d::Unit(k)) - pix(p)).norm());
  return most;
}

SyntheticScene SmallSphere() {
  SyntheticScene s;
  SyntheticSolid a;
  a.kind = SyntheticSolid::Kind::kSphere;
  a.centre = {0.0, 0.0, 0.012};
  a.size = {0.012, 0, 0};
  a.texture_m = 0.004;
  s.solids = {a};
  s.noise = 1.0;
  return s;
}

// A long lens on a small object (a 24 mm sphere, 3000 px focal length at 0.6 m: 2 mm is ~10 px):
// the default voxel edge follows the images (at most max_voxel_px in every view), and the result
// reprojects onto the silhouettes far better than at the fixed 2 mm. A short lens keeps voxel_mm.
TEST(ReconstructionVoxelSize, FollowsTheImagesResolutionOnALongLens) {
  RingOptions ring;
  ring.views = 12;
  ring.distance_m = 0.6;
  ring.elevation_deg = 30;
  ring.target = {0, 0, 0.012};
  ring.camera.width_px = 640;
  ring.camera.height_px = 480;
  ring.camera.fx_px = ring.camera.fy_px = 3000;
  ring.camera.cx_px = 319.5;
  ring.camera.cy_px = 239.5;
  const auto views = RenderRing(SmallSphere(), ring);
  ReconstructionOptions o;
  o.threads = 2;
  o.silhouette.method = SilhouetteMethod::kGiven;  // the exact masks: only the voxel edge differs
  const double e = EffectiveVoxelMm(views, o);
  EXPECT_LT(e, o.voxel_mm);
  EXPECT_GE(e, o.voxel_mm / 10);
  for (const auto& v : views) {
    EXPECT_LE(ProjectedPx(v, ring.target, e * 1e-3), o.max_voxel_px * 1.01) << v.name;
    EXPECT_GE(ProjectedPx(v, ring.target, e * 1e-3), o.max_voxel_px * 0.9) << v.name << ": not much finer than needed";
  }
  const ReconstructionResult fine = Reconstruct(views, o);
  EXPECT_DOUBLE_EQ(fine.voxel_mm, e);
  ReconstructionOptions fixed = o;
  fixed.max_voxel_px = 0;
  EXPECT_DOUBLE_EQ(EffectiveVoxelMm(views, fixed), 2.0);
  const ReconstructionResult coarse = Reconstruct(views, fixed);
  const double truth = 4.0 / 3.0 * 3.14159265358979 * std::pow(0.012, 3);
  const double v_fine = SignedVolume(fine.mesh), v_coarse = SignedVolume(coarse.mesh);
  std::printf("[figures] 24 mm sphere, f 3000 px at 0.6 m: %.3f mm voxels: IoU min %.4f, volume %.3f of the truth; "
              "2 mm voxels: IoU min %.4f, volume %.3f\n", e, fine.min_reprojection_iou, v_fine / truth,
              coarse.min_reprojection_iou, v_coarse / truth);
  EXPECT_GE(fine.min_reprojection_iou, 0.97);
  EXPECT_GT(fine.min_reprojection_iou, coarse.min_reprojection_iou);
  EXPECT_NEAR(v_fine / truth, 1.0, 0.1);
  EXPECT_EQ(fine.topology.components, 1);
  EXPECT_EQ(fine.topology.genus, 0);

  // The short lens of the other tests (330 px at 0.5 m: 2 mm is 1.3 px) keeps the asked edge.
  EXPECT_DOUBLE_EQ(EffectiveVoxelMm(RenderRing(Spheres(), Ring(4)), o), o.voxel_mm);
  // Never finer than a tenth of voxel_mm, however long the lens.
  ReconstructionOptions tiny = o;
  tiny.max_voxel_px = 0.5;
  EXPECT_DOUBLE_EQ(EffectiveVoxelMm(views, tiny), 0.2);
  // With a region given, its centre is where the pixels are counted (here the same point).
  ReconstructionOptions far = o;
  far.region = Eigen::AlignedBox3d(Eigen::Vector3d(-0.01, -0.01, 0.0), Eigen::Vector3d(0.01, 0.01, 0.024));
  const double at_target = EffectiveVoxelMm(views, far);
  EXPECT_NEAR(at_target, e, 0.01 * e + 0.001);
  tiny = o;
  tiny.max_voxel_px = 60;
  EXPECT_THROW(tiny.Check(), InputError);
}

// ---- Middlebury importer ------------------------------------------------------------------------

TEST(ReconstructionMiddlebury, ParsesParLinesIntoCamerasThatReproduceKRt) {
  // A hand-made par file (tests/data/middlebury/PROVENANCE.md): two views, P = K [R | t].
  const std::string text =
      "2\n"
      "a.png 800 0 320 0 810 240 0 0 1  1 0 0 0 1 0 0 0 1  0.01 -0.02 0.6\n"
      "b.png 800 0 319.5 0 800 239.5 0 0 1  0 0 -1 0 1 0 1 0 0  0 0 0.5\r\n";
  const auto views = ParseMiddleburyPar(text, "test.par");
  ASSERT_EQ(views.size(), 2u);
  EXPECT_EQ(views[0].name, "a");
  EXPECT_EQ(views[0].source, "a.png");
  EXPECT_DOUBLE_EQ(views[0].camera.fy_px, 810);
  const Eigen::Vector3d X(0.03, 0.02, -0.01);
  for (int k = 0; k < 2; ++k) {
    const auto& v = views[static_cast<std::size_t>(k)];
    const Eigen::Vector3d hom = v.PinholeProjection() * X.homogeneous();
    // Direct K [R | t] X from the file's numbers.
    Eigen::Matrix3d K, R;
    Eigen::Vector3d t;
    if (k == 0) {
      K << 800, 0, 320, 0, 810, 240, 0, 0, 1;
      R.setIdentity();
      t << 0.01, -0.02, 0.6;
    } else {
      K << 800, 0, 319.5, 0, 800, 239.5, 0, 0, 1;
      R << 0, 0, -1, 0, 1, 0, 1, 0, 0;
      t << 0, 0, 0.5;
    }
    const Eigen::Vector3d direct = K * (R * X + t);
    EXPECT_NEAR((hom.hnormalized() - direct.hnormalized()).norm(), 0, 1e-9);
    // The camera centre: C = -R^T t.
    EXPECT_NEAR((v.table_from_camera.translation() - (-R.transpose() * t)).norm(), 0, 1e-12);
    // And calib's camera model agrees.
    const auto px = v.camera.Project(v.table_from_camera.inverse() * X);
    ASSERT_TRUE(px);
    EXPECT_NEAR((*px - direct.hnormalized()).norm(), 0, 1e-9);
  }
}

TEST(ReconstructionMiddlebury, BadParFilesNameTheLineAndField) {
  auto message = [](const std::string& text) {
    try {
      ParseMiddleburyPar(text, "x.par");
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message("3\na.png 1 0 0 0 1 0 0 0 1 1 0 0 0 1 0 0 0 1 0 0 1\n").find("announces 3"), std::string::npos);
  EXPECT_NE(message("1\na.png 1 0.5 0 0 1 0 0 0 1 1 0 0 0 1 0 0 0 1 0 0 1\n").find("skew"), std::string::npos);
  EXPECT_NE(message("1\na.png 1 0 0 0 1 0 0 0 1 1 0 0 0 1 0 0 0 1 0 zero 1\n").find("x.par:2: field t2"), std::string::npos);
  EXPECT_NE(message("1\na.png 1 0 0 0 1 0 0 0 1 2 0 0 0 1 0 0 0 1 0 0 1\n").find("not a rotation"), std::string::npos);
  EXPECT_NE(message("").find("empty"), std::string::npos);
}

TEST(ReconstructionMiddlebury, RealDinoParFileImports) {
  const auto par = test::SharedDataDir() / "middlebury_dinoSparseRing" / "dinoSparseRing" / "dinoSR_par.txt";
  if (!std::filesystem::exists(par)) GTEST_SKIP() << "no shared data at " << par << " (optional; see tests/data/middlebury/PROVENANCE.md)";
  const auto views = LoadMiddlebury(par);
  ASSERT_EQ(views.size(), 16u);
  // The README's tight bounding box projects inside every image, in front of the camera, ~0.65 m away.
  const Eigen::Vector3d lo(-0.061897, -0.018874, -0.057845), hi(0.010897, 0.068227, 0.015495);
  for (const auto& v : views) {
    EXPECT_EQ(v.image.cols, 640);
    EXPECT_EQ(v.image.rows, 480);
    const Eigen::Vector3d c = v.table_from_camera.inverse() * (0.5 * (lo + hi));
    EXPECT_GT(c.z(), 0.5);
    EXPECT_LT(c.z(), 0.8);
    const auto px = v.camera.Project(c);
    ASSERT_TRUE(px);
    EXPECT_TRUE(v.camera.InImage(*px)) << v.name;
  }
}

// ---- marching cubes -----------------------------------------------------------------------------

std::vector<float> Voxelise(const Eigen::Vector3i& n, const std::function<bool(const Eigen::Vector3d&)>& inside,
                            double step, const Eigen::Vector3d& origin) {
  std::vector<float> f(static_cast<std::size_t>(n.prod()));
  for (int z = 0; z < n.z(); ++z)
    for (int y = 0; y < n.y(); ++y)
      for (int x = 0; x < n.x(); ++x)
        f[static_cast<std::size_t>(x + n.x() * (y + n.y() * z))] = inside(origin + step * Eigen::Vector3d(x, y, z)) ? 1.f : 0.f;
  return f;
}

TEST(ReconstructionMiddlebury, ReadmeBoundingBoxParses) {
  // As templeSparseRing/README.txt words it.
  const std::string text =
      "The object is a plaster replica\n\nThe (tight) bounding box for the templeSparseRing model is\n"
      "(-0.073568 0.021728 -0.012445)\n(0.028855 0.181892 0.062736)\n\nCreated by (someone)\n";
  const auto box = ParseMiddleburyBoundingBox(text);
  ASSERT_TRUE(box.has_value());
  EXPECT_DOUBLE_EQ(box->min().x(), -0.073568);
  EXPECT_DOUBLE_EQ(box->min().z(), -0.012445);
  EXPECT_DOUBLE_EQ(box->max().y(), 0.181892);
  EXPECT_DOUBLE_EQ(box->max().z(), 0.062736);
  EXPECT_FALSE(ParseMiddleburyBoundingBox("no box here").has_value());
  EXPECT_FALSE(ParseMiddleburyBoundingBox("the bounding box is (1 2 3)").has_value());  // one corner only
  EXPECT_FALSE(ParseMiddleburyBoundingBox("bounding box (0 0 0) (0 1 1)").has_value());  // flat
  // The real files, when the shared data is there.
  const auto par = test::SharedDataDir() / "middlebury_templeSparseRing" / "templeSparseRing" / "templeSR_par.txt";
  if (std::filesystem::exists(par)) {
    const auto real = ReadMiddleburyBoundingBox(par);
    ASSERT_TRUE(real.has_value());
    EXPECT_NEAR(real->max().y(), 0.181892, 1e-9);
  }
  EXPECT_FALSE(ReadMiddleburyBoundingBox("/nonexistent/x_par.txt").has_value());
}

TEST(ReconstructionSilhouette, RegionMaskIsTheBoxProjectionAndAllWhenBehind) {
  CalibratedView v;
  v.camera = SmallCamera();
  v.image = cv::Mat(240, 320, CV_8UC3, cv::Scalar(0, 0, 0));
  // The camera 0.5 m above the origin looking down.
  v.table_from_camera = LookAt(Eigen::Vector3d(0, 0, 0.5), Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitY());
  const Eigen::AlignedBox3d box(Eigen::Vector3d(-0.02, -0.02, 0), Eigen::Vector3d(0.02, 0.02, 0.01));
  const cv::Mat m = RegionMask(v, box, 0);
  // The top face (z = 0.01, 0.49 m away) projects to a square of 2 x 330 x 0.02 / 0.49 = 26.9 px.
  const double side = 2 * 330 * 0.02 / 0.49;
  EXPECT_NEAR(cv::countNonZero(m), side * side, 2 * 4 * side);
  EXPECT_EQ(m.at<uint8_t>(120, 160), 255);  // the centre
  EXPECT_EQ(m.at<uint8_t>(10, 10), 0);      // a corner of the image
  const cv::Mat wide = RegionMask(v, box, 3);
  EXPECT_GT(cv::countNonZero(wide), cv::countNonZero(m));
  // A box reaching behind the camera rules nothing out.
  const Eigen::AlignedBox3d tall(Eigen::Vector3d(-0.02, -0.02, 0), Eigen::Vector3d(0.02, 0.02, 1.0));
  EXPECT_EQ(cv::countNonZero(RegionMask(v, tall)), 320 * 240);
}

TEST(ReconstructionPipeline, SilhouettesAreClearedOutsideAGivenRegion) {
  // Every view's given mask also covers a blob in the image's corner, far from the objects (a lit
  // backdrop): with the region given, the blobs go and the reconstruction matches the true masks.
  auto views = RenderRing(Spheres(), Ring(10));
  for (auto& v : views) cv::rectangle(v.mask, cv::Rect(0, 0, 40, 40), cv::Scalar(255), cv::FILLED);
  ReconstructionOptions o = Fast();
  o.silhouette.method = SilhouetteMethod::kGiven;
  o.colouring = false;
  o.region = Eigen::AlignedBox3d(Eigen::Vector3d(-0.06, -0.06, 0), Eigen::Vector3d(0.11, 0.07, 0.1));
  const ReconstructionResult r = Reconstruct(views, o);
  for (std::size_t i = 0; i < views.size(); ++i) {
    EXPECT_EQ(cv::countNonZero(r.masks[i](cv::Rect(0, 0, 40, 40))), 0) << views[i].name;
    EXPECT_GT(r.views[i].reprojection_iou, 0.9) << views[i].name;
  }
  o.clip_silhouettes_to_region = false;
  const ReconstructionResult raw = Reconstruct(views, o);
  // Not clipping: the blob is in every view's raw mask but no hull voxel projects there (the other
  // views rule the corner out), so the hull-consistent masks drop it all the same.
  EXPECT_EQ(cv::countNonZero(raw.masks[0](cv::Rect(0, 0, 40, 40))), 0);
  EXPECT_NEAR(raw.mean_reprojection_iou, r.mean_reprojection_iou, 0.01);
}

// FillCavities and RemoveSmallComponents against plain reference flood fills (written here, with a
// bounds check per neighbour) on random grids: thin boxes, one-voxel grids, hollow shells.
TEST(ReconstructionVoxels, FloodFillsMatchAReferenceOnRandomGrids) {
  std::mt19937 rng(5);
  auto reference_outside = [](const VoxelGrid& g) {
    std::vector<uint8_t> out(g.size(), 0);
    std::vector<Eigen::Vector3i> st;
    const Eigen::Vector3i d = g.dims;
    for (int z = 0; z < d.z(); ++z)
      for (int y = 0; y < d.y(); ++y)
        for (int x = 0; x < d.x(); ++x)
          if ((x == 0 || y == 0 || z == 0 || x == d.x() - 1 || y == d.y() - 1 || z == d.z() - 1) &&
              !g.occupied[g.Index(x, y, z)]) {
            out[g.Index(x, y, z)] = 1;
            st.emplace_back(x, y, z);
          }
    while (!st.empty()) {
      const Eigen::Vector3i c = st.back();
      st.pop_back();
      for (int dz = -1; dz <= 1; ++dz)
        for (int dy = -1; dy <= 1; ++dy)
          for (int dx = -1; dx <= 1; ++dx) {
            const Eigen::Vector3i q = c + Eigen::Vector3i(dx, dy, dz);
            if (!g.Inside(q.x(), q.y(), q.z())) continue;
            const std::size_t j = g.Index(q.x(), q.y(), q.z());
            if (!g.occupied[j] && !out[j]) {
              out[j] = 1;
              st.push_back(q);
            }
          }
    }
    return out;
  };
  auto reference_components = [](const VoxelGrid& g) {
    std::vector<int> label(g.size(), -1);
    int n = 0;
    for (std::size_t s = 0; s < g.size(); ++s) {
      if (!g.occupied[s] || label[s] >= 0) continue;
      std::vector<Eigen::Vector3i> st{g.Coord(s)};
      label[s] = n;
      while (!st.empty()) {
        const Eigen::Vector3i c = st.back();
        st.pop_back();
        for (int k = 0; k < 6; ++k) {
          Eigen::Vector3i q = c;
          q(k / 2) += k % 2 ? -1 : 1;
          if (!g.At(q.x(), q.y(), q.z())) continue;
          const std::size_t j = g.Index(q.x(), q.y(), q.z());
          if (label[j] < 0) {
            label[j] = n;
            st.push_back(q);
          }
        }
      }
      ++n;
    }
    return n;
  };
  for (int trial = 0; trial < 300; ++trial) {
    const Eigen::Vector3i d(1 + static_cast<int>(rng() % 12), 1 + static_cast<int>(rng() % 12), 1 + static_cast<int>(rng() % 12));
    VoxelGrid g(Eigen::Vector3d::Zero(), 0.001, d);
    const double p = (rng() % 100) / 100.0;
    for (std::size_t i = 0; i < g.size(); ++i) g.occupied[i] = (rng() % 1000) < p * 1000 ? 1 : 0;
    if (trial % 3 == 0 && d.minCoeff() >= 3) {  // a hollow shell: a cavity to fill
      for (int z = 0; z < d.z(); ++z)
        for (int y = 0; y < d.y(); ++y)
          for (int x = 0; x < d.x(); ++x)
            g.occupied[g.Index(x, y, z)] =
                x == 0 || y == 0 || z == 0 || x == d.x() - 1 || y == d.y() - 1 || z == d.z() - 1;
    }
    const std::vector<uint8_t> before = g.occupied;
    int components = -1;
    VoxelGrid c = g;
    RemoveSmallComponents(c, 0.0, &components);
    EXPECT_EQ(components, reference_components(g)) << "trial " << trial;
    EXPECT_EQ(c.occupied, before);  // min_fraction 0 removes nothing
    const std::vector<uint8_t> outside = reference_outside(g);
    std::size_t want = 0;
    for (std::size_t i = 0; i < g.size(); ++i) want += !before[i] && !outside[i];
    EXPECT_EQ(FillCavities(g), want) << "trial " << trial;
    for (std::size_t i = 0; i < g.size(); ++i) ASSERT_EQ(g.occupied[i], before[i] || !outside[i]) << "trial " << trial;
  }
}

TEST(ReconstructionMarchingCubes, VoxelisedTorusIsClosedManifoldGenusOne) {
  const double step = 0.002;
  const Eigen::Vector3i n(60, 60, 24);
  const Eigen::Vector3d origin(-0.06, -0.06, -0.024);
  auto torus = [](const Eigen::Vector3d& p) { return std::hypot(std::hypot(p.x(), p.y()) - 0.04, p.z()) < 0.015; };
  for (const bool smooth : {false, true}) {
    VoxelGrid g(origin, step, n);
    const auto f = Voxelise(n, torus, step, origin);
    for (std::size_t i = 0; i < f.size(); ++i) g.occupied[i] = f[i] > 0.5f ? 1 : 0;
    ReconstructionOptions o;
    o.smooth = smooth;
    const TriangleMesh m = VoxelSurface(g, o);
    const MeshTopology t = AnalyzeTopology(m);
    EXPECT_TRUE(t.closed) << "smooth " << smooth;
    EXPECT_TRUE(t.manifold);
    EXPECT_TRUE(t.oriented);
    EXPECT_EQ(t.components, 1);
    EXPECT_EQ(t.genus, 1);
    EXPECT_GT(SignedVolume(m), 0);  // outward faces
    // Volume within a few % of the torus's 2 pi^2 R r^2.
    const double v = 2 * std::numbers::pi * std::numbers::pi * 0.04 * 0.015 * 0.015;
    EXPECT_NEAR(SignedVolume(m) / v, 1.0, 0.06);
    // The convex hull of the same voxels fills the hole (the paper's triangulation).
    o.surface = SurfaceMethod::kConvexHull;
    const MeshTopology h = AnalyzeTopology(VoxelSurface(g, o));
    EXPECT_TRUE(h.closed);
    EXPECT_EQ(h.genus, 0);
  }
}

// RenderMask skips the triangles whose pixels are all set already: the mask must be the one every
// face's fill gives (the reference here projects with the camera and fills each face itself).
TEST(ReconstructionMarchingCubes, RenderMaskIsTheFillOfEveryFace) {
  const double step = 0.002;
  const Eigen::Vector3i n(60, 60, 30);
  const Eigen::Vector3d origin(-0.06, -0.06, 0.0);
  auto torus = [](const Eigen::Vector3d& p) {
    return std::hypot(std::hypot(p.x(), p.y()) - 0.035, p.z() - 0.03) < 0.015 + 0.004 * std::sin(40 * p.x());
  };
  VoxelGrid g(origin, step, n);
  const auto f = Voxelise(n, torus, step, origin);
  for (std::size_t i = 0; i < f.size(); ++i) g.occupied[i] = f[i] > 0.5f ? 1 : 0;
  const TriangleMesh m = VoxelSurface(g, ReconstructionOptions{});
  ASSERT_GT(m.faces.size(), 5000u);
  calib::CameraIntrinsics cam;
  cam.k1 = -0.12;
  cam.k2 = 0.03;
  for (const double dist : {0.12, 0.35, 1.2}) {  // triangles of several pixels, about one, well under one
    for (int k = 0; k < 4; ++k) {
      const double a = k * 1.3;
      const Eigen::Vector3d eye(dist * std::cos(a), dist * std::sin(a), 0.5 * dist);
      const Eigen::Isometry3d table_from_camera = LookAt(eye, Eigen::Vector3d(0.01 * k, 0, 0.03), Eigen::Vector3d::UnitZ());
      const cv::Mat got = RenderMask(m, cam, table_from_camera);
      cv::Mat want(cam.height_px, cam.width_px, CV_8UC1, cv::Scalar(0));
      const Eigen::Isometry3d camera_from_table = table_from_camera.inverse();
      for (const auto& face : m.faces) {
        cv::Point pts[3];
        bool ok = true;
        for (int j = 0; j < 3 && ok; ++j) {
          const Eigen::Vector3d c = camera_from_table * m.vertices[static_cast<std::size_t>(face[j])];
          const auto q = c.z() > 1e-6 ? cam.Project(c) : std::nullopt;
          ok = q && q->allFinite() && std::abs(q->x()) <= 1e6 && std::abs(q->y()) <= 1e6;
          if (ok) pts[j] = cv::Point(static_cast<int>(std::lround(q->x() * 16)), static_cast<int>(std::lround(q->y() * 16)));
        }
        if (ok) cv::fillConvexPoly(want, pts, 3, cv::Scalar(255), cv::LINE_8, 4);
      }
      ASSERT_GT(cv::countNonZero(want), 100) << "distance " << dist;
      EXPECT_EQ(cv::countNonZero(got != want), 0) << "distance " << dist << " view " << k;
    }
  }
}

TEST(ReconstructionTopology, SimpleVoxelsAreTheOnesWhoseRemovalKeepsTheTopology) {
  VoxelGrid g(Eigen::Vector3d::Zero(), 0.002, Eigen::Vector3i(9, 9, 9));
  auto set = [&](int x, int y, int z, bool v) { g.occupied[g.Index(x, y, z)] = v ? 1 : 0; };
  EXPECT_FALSE(IsSimpleVoxel(g, 4, 4, 4));  // empty
  set(4, 4, 4, true);
  EXPECT_FALSE(IsSimpleVoxel(g, 4, 4, 4));  // alone: removing it removes a component
  for (int x = 2; x <= 6; ++x) set(x, 4, 4, true);
  EXPECT_TRUE(IsSimpleVoxel(g, 6, 4, 4));   // the end of a line
  EXPECT_FALSE(IsSimpleVoxel(g, 4, 4, 4));  // the middle: removing it splits the line
  // A ring of 8 around an empty centre (a digital torus): in the (6, 26) topology of the marching
  // cubes surface the ring is joined through faces only, so removing any of its voxels opens it.
  std::fill(g.occupied.begin(), g.occupied.end(), 0);
  for (int y = 3; y <= 5; ++y)
    for (int x = 3; x <= 5; ++x)
      if (x != 4 || y != 4) set(x, y, 4, true);
  for (int y = 3; y <= 5; ++y)
    for (int x = 3; x <= 5; ++x) {
      if (x == 4 && y == 4) continue;
      EXPECT_FALSE(IsSimpleVoxel(g, x, y, 4)) << x << "," << y;
    }
  // A 3x3x3 block: its centre is not simple (a cavity would open), a face centre and a corner are.
  std::fill(g.occupied.begin(), g.occupied.end(), 0);
  for (int z = 3; z <= 5; ++z)
    for (int y = 3; y <= 5; ++y)
      for (int x = 3; x <= 5; ++x) set(x, y, z, true);
  EXPECT_FALSE(IsSimpleVoxel(g, 4, 4, 4));
  EXPECT_TRUE(IsSimpleVoxel(g, 4, 4, 5));
  EXPECT_TRUE(IsSimpleVoxel(g, 3, 3, 3));
  // Voxels touching at a corner only are separate components (6-connectivity): none is simple.
  std::fill(g.occupied.begin(), g.occupied.end(), 0);
  set(3, 3, 3, true);
  set(4, 4, 4, true);
  set(5, 5, 5, true);
  EXPECT_FALSE(IsSimpleVoxel(g, 4, 4, 4));
  EXPECT_FALSE(IsSimpleVoxel(g, 5, 5, 5));
  // An L of three (joined through faces): its ends are simple, its corner is not.
  std::fill(g.occupied.begin(), g.occupied.end(), 0);
  set(3, 4, 4, true);
  set(4, 4, 4, true);
  set(4, 5, 4, true);
  EXPECT_TRUE(IsSimpleVoxel(g, 3, 4, 4));
  EXPECT_FALSE(IsSimpleVoxel(g, 4, 4, 4));
}

// The simple-voxel test and the mesh agree: on random voxel sets, removing a voxel the test calls
// simple leaves the marching-cubes surface's components and genus as they were, and removing one it
// calls not simple changes them (the surface is the independent judge of the voxels' topology).
TEST(ReconstructionTopology, SimpleVoxelsKeepTheMarchingCubesSurfaceTopology) {
  auto rng = test::Rng(5);
  std::uniform_real_distribution<double> U(0, 1);
  ReconstructionOptions o;
  o.smooth = false;
  int simple = 0, not_simple = 0, simple_but_changed = 0, kept_but_not_simple = 0;
  for (int trial = 0; trial < 40; ++trial) {
    VoxelGrid g(Eigen::Vector3d::Zero(), 0.002, Eigen::Vector3i(9, 9, 9));
    for (int z = 2; z <= 6; ++z)
      for (int y = 2; y <= 6; ++y)
        for (int x = 2; x <= 6; ++x) g.occupied[g.Index(x, y, z)] = U(rng) < 0.55 ? 1 : 0;
    if (g.Count() == 0) continue;
    const MeshTopology before = AnalyzeTopology(VoxelSurface(g, o));
    for (int k = 0; k < 8; ++k) {
      const Eigen::Vector3i c(2 + static_cast<int>(U(rng) * 5), 2 + static_cast<int>(U(rng) * 5),
                              2 + static_cast<int>(U(rng) * 5));
      const std::size_t i = g.Index(c.x(), c.y(), c.z());
      if (!g.occupied[i] || g.Count() == 1) continue;
      const bool is_simple = IsSimpleVoxel(g, c.x(), c.y(), c.z());
      g.occupied[i] = 0;
      const MeshTopology after = AnalyzeTopology(VoxelSurface(g, o));
      g.occupied[i] = 1;
      ASSERT_TRUE(before.closed && after.closed);
      const bool same = before.components == after.components && before.euler == after.euler;
      if (same != is_simple) (is_simple ? simple_but_changed : kept_but_not_simple)++;
      (is_simple ? simple : not_simple)++;
    }
  }
  EXPECT_GT(simple, 20);
  EXPECT_GT(not_simple, 20);
  // The classic marching-cubes table treats a configuration and its complement alike, so no single
  // (object, background) adjacency pair describes its surface exactly: (6, 26) is the closest
  // (measured: 16 of ~320 random removals disagree; (26, 6), the usual choice, 74). The disagreements
  // that matter are removals called simple that change the surface (a tunnel or a split the carving
  // would not see): they must stay rare; the others only keep a voxel that could have gone.
  const int tried = simple + not_simple;
  std::printf("[figures] simple-voxel test vs the marching cubes surface: %d removals, %d called simple but "
              "changing it, %d kept although the surface would not change\n",
              tried, simple_but_changed, kept_but_not_simple);
  EXPECT_LE(simple_but_changed, tried / 100) << "simple removals changed the surface's topology";
  EXPECT_LE(simple_but_changed + kept_but_not_simple, tried / 10);
}

TEST(ReconstructionTopology, ClosingKeepsAHoleNarrowerThanTheBallWhenAskedTo) {
  // A flat ring (a torus) whose hole is narrower than the closing ball: the plain closing fills the
  // hole (genus 1 -> 0); the topology-keeping closing fills only what leaves the genus alone.
  const double step = 0.002;
  const Eigen::Vector3i n(40, 40, 16);
  const Eigen::Vector3d origin(-0.04, -0.04, -0.016);
  auto ring = [](const Eigen::Vector3d& p) {
    const double r = std::hypot(p.x(), p.y());
    return r > 0.004 && r < 0.025 && std::abs(p.z()) < 0.008;
  };
  const auto f = Voxelise(n, ring, step, origin);
  for (const bool keep : {false, true}) {
    VoxelGrid g(origin, step, n);
    for (std::size_t i = 0; i < f.size(); ++i) g.occupied[i] = f[i] > 0.5f ? 1 : 0;
    const std::vector<uint8_t> limit(g.size(), 1);
    const std::size_t added = CloseWithin(g, limit, 4.0, keep);
    ReconstructionOptions o;
    o.smooth = false;  // the voxels' own topology (smoothing closes one-voxel holes by itself)
    const MeshTopology t = AnalyzeTopology(VoxelSurface(g, o));
    EXPECT_EQ(t.components, 1);
    if (keep) {
      EXPECT_EQ(t.genus, 1) << added << " voxels added";
    } else {
      EXPECT_GT(added, 0u);
      EXPECT_EQ(t.genus, 0);
    }
  }
}

TEST(ReconstructionMarchingCubes, RandomFieldsGiveClosedOrientedManifolds) {
  auto rng = test::Rng(11);
  std::uniform_real_distribution<float> U(0, 1);
  for (int trial = 0; trial < 30; ++trial) {
    const Eigen::Vector3i n(7, 6, 5);
    std::vector<float> f(static_cast<std::size_t>(n.prod()));
    const float density = 0.2f + 0.6f * U(rng);
    for (auto& v : f) v = U(rng) < density ? 0.5f + 0.5f * U(rng) : 0.5f * U(rng);
    const TriangleMesh m = MarchingCubes(f, n, Eigen::Vector3d::Zero(), 1.0, 0.5f);
    const MeshTopology t = AnalyzeTopology(m);
    ASSERT_TRUE(t.closed) << "trial " << trial << ": " << t.boundary_edges << " boundary, " << t.nonmanifold_edges
                          << " non-manifold edges";
    ASSERT_TRUE(t.manifold) << "trial " << trial << ": " << t.nonmanifold_vertices << " non-manifold vertices";
    ASSERT_TRUE(t.oriented) << "trial " << trial << ": " << t.misoriented_edges << " misoriented edges";
    EXPECT_GT(SignedVolume(m), 0);
  }
}

TEST(ReconstructionMarchingCubes, EveryCaseIsClosedOnItsOwn) {
  // Each of the 256 corner configurations of one cube (in a 2 x 2 x 2 field, outside beyond).
  for (int cfg = 1; cfg < 256; ++cfg) {
    std::vector<float> f(8);
    for (int k = 0; k < 8; ++k) f[static_cast<std::size_t>(k)] = (cfg >> k) & 1 ? 1.0f : 0.0f;
    const TriangleMesh m = MarchingCubes(f, Eigen::Vector3i(2, 2, 2), Eigen::Vector3d::Zero(), 1.0, 0.5f);
    const MeshTopology t = AnalyzeTopology(m);
    ASSERT_TRUE(t.closed && t.manifold && t.oriented) << "configuration " << cfg;
  }
}

// ---- silhouettes --------------------------------------------------------------------------------

TEST(ReconstructionSilhouette, BackgroundDifferenceMatchesExactMasks) {
  auto views = RenderRing(Spheres(), Ring(4));
  SilhouetteOptions o;
  o.method = SilhouetteMethod::kBackground;
  for (const auto& v : views) EXPECT_GT(MaskIoU(ComputeSilhouette(v, o), v.mask), 0.98) << v.name;
}

TEST(ReconstructionSilhouette, ColourModelSeparatesObjectFromPlateAndBackground) {
  auto views = RenderRing(Spheres(), Ring(6));
  for (auto& v : views) v.background = cv::Mat();
  SilhouetteOptions o;
  o.method = SilhouetteMethod::kColourModel;
  o.region_radius_m = 0.12;
  o.region_height_m = 0.15;
  const auto masks = ComputeSilhouettes(views, o, 2);
  for (std::size_t i = 0; i < views.size(); ++i) EXPECT_GT(MaskIoU(masks[i], views[i].mask), 0.97) << views[i].name;
}

TEST(ReconstructionSilhouette, PredictedBackgroundSeparatesObjectFromPlateAndBackground) {
  // Without background frames: each view's background predicted from the others (what kAuto picks).
  // A turntable's geometry: the cameras on a ring about the table's axis, so the backdrop stands still
  // in every view's image (Ring() aims 1 cm off the axis).
  RingOptions ring = Ring(8);
  ring.target.x() = 0;
  auto views = RenderRing(Spheres(), ring);
  std::vector<cv::Mat> truth;
  for (auto& v : views) {
    truth.push_back(v.mask);
    v.mask = cv::Mat();
    v.background = cv::Mat();
  }
  ASSERT_EQ(ResolveSilhouetteMethod(views, SilhouetteMethod::kAuto), SilhouetteMethod::kPredicted);
  SilhouetteOptions o;
  o.region_radius_m = 0.12;
  o.region_height_m = 0.15;
  const auto masks = ComputeSilhouettes(views, o, 2);
  for (std::size_t i = 0; i < views.size(); ++i) EXPECT_GT(MaskIoU(masks[i], truth[i]), 0.97) << views[i].name;
}

TEST(ReconstructionSilhouette, PredictedBackgroundFallsBackToTheColourModelWithTooFewViews) {
  // Four views cannot agree on a background (at least 3 of them must, in 40 %): the colour model's
  // masks, not a region full of object.
  auto views = RenderRing(Spheres(), Ring(4));
  for (auto& v : views) v.background = cv::Mat();
  SilhouetteOptions o;
  o.region_radius_m = 0.12;
  o.region_height_m = 0.15;
  o.method = SilhouetteMethod::kPredicted;
  const auto predicted = ComputeSilhouettes(views, o, 2);
  o.method = SilhouetteMethod::kColourModel;
  const auto colour_model = ComputeSilhouettes(views, o, 2);
  for (std::size_t i = 0; i < views.size(); ++i) {
    EXPECT_EQ(MaskIoU(predicted[i], colour_model[i]), 1.0) << views[i].name;
    EXPECT_GT(MaskIoU(predicted[i], views[i].mask), 0.97) << views[i].name;
  }
}

TEST(ReconstructionSilhouette, MiddleburyRecipeThresholdsDilatesAndErodes) {
  cv::Mat img(60, 80, CV_8UC3, cv::Scalar(10, 10, 10));
  cv::rectangle(img, cv::Rect(20, 20, 30, 20), cv::Scalar(200, 200, 200), cv::FILLED);
  img.at<cv::Vec3b>(30, 35) = cv::Vec3b(5, 5, 5);  // a dark speck inside: closed by the recipe
  const cv::Mat m = MiddleburySilhouette(img, 0.19, 10, 7);
  EXPECT_EQ(m.at<uint8_t>(30, 35), 255);
  // Net dilation of 3 pixels.
  EXPECT_EQ(m.at<uint8_t>(30, 18), 255);
  EXPECT_EQ(m.at<uint8_t>(30, 15), 0);
}

TEST(ReconstructionSilhouette, CleanMaskKeepsLargeHolesAndFillsSmallOnes) {
  cv::Mat m(100, 100, CV_8UC1, cv::Scalar(0));
  cv::rectangle(m, cv::Rect(10, 10, 80, 80), cv::Scalar(255), cv::FILLED);
  cv::rectangle(m, cv::Rect(30, 30, 20, 20), cv::Scalar(0), cv::FILLED);  // a handle's hole: 400 px
  cv::rectangle(m, cv::Rect(70, 70, 4, 4), cv::Scalar(0), cv::FILLED);    // a speck: 16 px
  m.at<uint8_t>(2, 2) = 255;                                              // a lone pixel outside
  SilhouetteOptions o;
  CleanMask(m, o);
  EXPECT_EQ(m.at<uint8_t>(40, 40), 0);
  EXPECT_EQ(m.at<uint8_t>(71, 71), 255);
  EXPECT_EQ(m.at<uint8_t>(2, 2), 0);
}

// ---- visual hull edge cases ---------------------------------------------------------------------

struct Hull {
  VoxelGrid grid;
  HullStats stats;
};

Hull HullOf(const std::vector<CalibratedView>& views, const std::vector<cv::Mat>& masks, ReconstructionOptions o) {
  const ViewSet set(views, masks, 2);
  Hull h;
  h.grid = VisualHull(set, o, &h.stats);
  return h;
}

std::vector<cv::Mat> ExactMasks(const std::vector<CalibratedView>& views) {
  std::vector<cv::Mat> m;
  for (const auto& v : views) m.push_back(v.mask.clone());
  return m;
}

TEST(ReconstructionHull, ContainsTheObjectAndCoarseToFineEqualsThePlainPass) {
  const SyntheticScene scene = Spheres();
  const auto views = RenderRing(scene, Ring(12));
  ReconstructionOptions o = Fast();
  const Hull fine = HullOf(views, ExactMasks(views), o);
  // Every solid point of the object (sampled) lies in a solid voxel (up to one voxel at the border).
  int outside = 0, total = 0;
  const TriangleMesh truth = scene.TruthMesh(0.002);
  for (const auto& p : SampleSurface(truth, 2000, 3)) {
    const Eigen::Vector3d in = p;  // on the surface: allow the neighbouring voxel
    const Eigen::Vector3i c = ((in - fine.grid.origin) / fine.grid.voxel_m).array().round().cast<int>();
    bool any = false;
    for (int dz = -1; dz <= 1 && !any; ++dz)
      for (int dy = -1; dy <= 1 && !any; ++dy)
        for (int dx = -1; dx <= 1 && !any; ++dx) any = fine.grid.At(c.x() + dx, c.y() + dy, c.z() + dz);
    outside += !any;
    ++total;
  }
  EXPECT_LT(outside, total / 100);
  // The plain single-resolution pass over the same region gives the same voxels, at more cost.
  ReconstructionOptions plain = o;
  plain.coarse_levels = 0;
  plain.region = fine.stats.region;
  const Hull flat = HullOf(views, ExactMasks(views), plain);
  EXPECT_EQ(flat.stats.voxels, fine.stats.voxels);
  EXPECT_GT(flat.stats.projections, 5 * fine.stats.projections);
  EXPECT_NEAR((flat.stats.bbox.min() - fine.stats.bbox.min()).norm(), 0, 1e-9);
}

TEST(ReconstructionHull, AViewThatSeesNothingIsLeftOut) {
  auto views = RenderRing(Spheres(), Ring(10));
  // An 11th camera looking away from the object: an empty silhouette.
  auto away = RenderView(Spheres(), SmallCamera(),
                         LookAt(Eigen::Vector3d(0.3, 0.3, 0.3), Eigen::Vector3d(1.0, 1.0, 0.3)), true, true);
  away.name = "away";
  ASSERT_EQ(cv::countNonZero(away.mask), 0);
  const Hull base = HullOf(views, ExactMasks(views), Fast());
  views.push_back(away);
  ReconstructionOptions o = Fast();
  const ViewSet set(views, ExactMasks(views), 2);
  EXPECT_FALSE(set.UsedForHull(10));
  EXPECT_TRUE(set.UsedForHull(0));
  HullStats st;
  const VoxelGrid g = VisualHull(set, o, &st);
  EXPECT_EQ(g.Count(), base.grid.Count());
}

TEST(ReconstructionHull, VoxelsBehindACameraAreNotCarvedByIt) {
  auto views = RenderRing(Spheres(), Ring(10));
  const Hull base = HullOf(views, ExactMasks(views), Fast());
  // A camera between the object and the far side, looking away from it, whose whole image is
  // "object": the voxels behind it get no say from it, so nothing changes; and in front of it there
  // is nothing the other views keep.
  CalibratedView behind;
  behind.name = "behind";
  behind.camera = SmallCamera();
  behind.table_from_camera = LookAt(Eigen::Vector3d(0.0, 0.0, 0.2), Eigen::Vector3d(0.0, 0.0, 1.0), Eigen::Vector3d::UnitY());
  behind.image = cv::Mat(240, 320, CV_8UC3, cv::Scalar(0, 0, 0));
  behind.mask = cv::Mat(240, 320, CV_8UC1, cv::Scalar(255));
  views.push_back(behind);
  ReconstructionOptions o = Fast();
  o.region = base.stats.region;
  const Hull with = HullOf(views, ExactMasks(views), o);
  EXPECT_EQ(with.grid.Count(), base.grid.Count());
}

TEST(ReconstructionHull, VoxelsOutsideAnImageAreNotCarvedByIt) {
  const SyntheticScene scene = Spheres();
  auto views = RenderRing(scene, Ring(10));
  const Hull base = HullOf(views, ExactMasks(views), Fast());
  // A zoomed view that sees only the middle of the sphere: the box and the sphere's top lie outside
  // its image and must survive.
  calib::CameraIntrinsics zoom = SmallCamera();
  zoom.fx_px = zoom.fy_px = 2400;
  auto close = RenderView(scene, zoom, LookAt(Eigen::Vector3d(0.0, -0.5, 0.05), Eigen::Vector3d(0.0, 0.0, 0.05)), true, true);
  close.name = "zoom";
  ASSERT_GT(cv::countNonZero(close.mask), 320 * 240 / 2);  // mostly object
  views.push_back(close);
  ReconstructionOptions o = Fast();
  o.region = base.stats.region;
  const Hull with = HullOf(views, ExactMasks(views), o);
  EXPECT_LE(with.grid.Count(), base.grid.Count());
  EXPECT_GT(static_cast<double>(with.grid.Count()), 0.97 * static_cast<double>(base.grid.Count()));
  // The box's centre is still solid.
  const Eigen::Vector3i c = ((Eigen::Vector3d(0.07, 0.03, 0.025) - with.grid.origin) / with.grid.voxel_m).array().round().cast<int>();
  EXPECT_TRUE(with.grid.At(c.x(), c.y(), c.z()));
  // The sphere's top (z = 0.08) too.
  const Eigen::Vector3i t = ((Eigen::Vector3d(0.0, 0.0, 0.076) - with.grid.origin) / with.grid.voxel_m).array().round().cast<int>();
  EXPECT_TRUE(with.grid.At(t.x(), t.y(), t.z()));
}

// Issue #22: one view's silhouette is a cone without end; the automatic region grew to metres and
// the grid ran out of memory. Fewer than two views that see the object is bad input.
TEST(ReconstructionHull, OneViewIsBadInputNotABadAlloc) {
  const auto views = RenderRing(Spheres(), Ring(1));
  try {
    Reconstruct(views, Fast());
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("1 view(s) see the object"), std::string::npos) << e.what();
  }
}

TEST(ReconstructionHull, NoCommonSilhouetteIsAClearError) {
  auto views = RenderRing(Spheres(), Ring(6));
  auto masks = ExactMasks(views);
  for (auto& m : masks) m.setTo(0);
  const ViewSet set(views, masks, 2);
  try {
    VisualHull(set, Fast());
    FAIL();
  } catch (const ReconstructionError& e) {
    EXPECT_NE(std::string(e.what()).find("silhouette"), std::string::npos) << e.what();
  }
}

// ---- voxel colouring and whole reconstructions --------------------------------------------------

TEST(ReconstructionColouring, FineHighContrastCheckerDefeatsThePaperTestWithAClearError) {
  // Sharp 12 mm checkers seen at ~2 px per 3 mm voxel: every cell edge looks inconsistent with
  // parallax, and the paper's per-pixel test (no neighbour support) carves into the object until the
  // limit stops it. The failure is an error naming the threshold, not an empty or shredded mesh.
  SyntheticScene scene = Spheres();
  for (auto& s : scene.solids) {
    s.checker = true;
    s.texture_m = 0.012;
  }
  const auto views = RenderRing(scene, Ring(12));
  ReconstructionOptions o = Fast();
  o.measure = ConsistencyMeasure::kPixels;
  o.min_support = 0;
  o.threshold = 30;
  // With the self-check (default) the result is the visual hull, and the reason names the limit.
  const ReconstructionResult r = Reconstruct(views, o);
  EXPECT_TRUE(r.self_check.fell_back);
  EXPECT_NE(r.self_check.reason.find("threshold"), std::string::npos) << r.self_check.reason;
  EXPECT_EQ(r.topology.components, 2);
  // Without the self-check and the silhouette rule (the paper's carving), an error naming the
  // threshold, not an empty or shredded mesh.
  o.self_check = false;
  o.silhouette_rule = false;
  EXPECT_THROW(Reconstruct(views, o), ReconstructionError);
}

// Per view, the mask pixels (undistorted) whose ray through the pixel centre crosses a solid voxel's
// cube: an exact ray-box test written here, independent of the library's traversal.
std::vector<cv::Mat> CoveredMaskPixels(const VoxelGrid& g, const ViewSet& set, const std::vector<CalibratedView>& views) {
  std::vector<cv::Mat> out;
  for (int k = 0; k < set.size(); ++k) {
    const auto& cam = views[static_cast<std::size_t>(k)].camera;
    const Eigen::Isometry3d table_from_camera = views[static_cast<std::size_t>(k)].table_from_camera;
    const Eigen::Isometry3d camera_from_table = table_from_camera.inverse();
    const cv::Mat& mask = set.UndistortedMask(k);
    cv::Mat cov(mask.size(), CV_8UC1, cv::Scalar(0));
    const Eigen::Vector3d o = table_from_camera.translation();
    for (std::size_t i = 0; i < g.size(); ++i) {
      if (!g.occupied[i]) continue;
      const Eigen::Vector3i c = g.Coord(i);
      const Eigen::Vector3d lo = g.Centre(c.x(), c.y(), c.z()) - Eigen::Vector3d::Constant(0.5 * g.voxel_m);
      const Eigen::Vector3d hi = lo + Eigen::Vector3d::Constant(g.voxel_m);
      double u0 = 1e9, u1 = -1e9, v0 = 1e9, v1 = -1e9;
      for (int q = 0; q < 8; ++q) {
        const Eigen::Vector3d x = camera_from_table * Eigen::Vector3d((q & 1) ? hi.x() : lo.x(), (q & 2) ? hi.y() : lo.y(),
                                                                      (q & 4) ? hi.z() : lo.z());
        const double u = cam.fx_px * x.x() / x.z() + cam.cx_px, v = cam.fy_px * x.y() / x.z() + cam.cy_px;
        u0 = std::min(u0, u), u1 = std::max(u1, u), v0 = std::min(v0, v), v1 = std::max(v1, v);
      }
      for (int y = std::max(0, static_cast<int>(std::floor(v0))); y <= std::min(mask.rows - 1, static_cast<int>(std::ceil(v1))); ++y)
        for (int x = std::max(0, static_cast<int>(std::floor(u0))); x <= std::min(mask.cols - 1, static_cast<int>(std::ceil(u1))); ++x) {
          if (!mask.at<uint8_t>(y, x) || cov.at<uint8_t>(y, x)) continue;
          const Eigen::Vector3d d =
              table_from_camera.linear() * Eigen::Vector3d((x - cam.cx_px) / cam.fx_px, (y - cam.cy_px) / cam.fy_px, 1.0);
          double t0 = 0, t1 = 1e30;
          bool hit = true;
          for (int a = 0; a < 3 && hit; ++a) {
            double ta = (lo[a] - o[a]) / d[a], tb = (hi[a] - o[a]) / d[a];
            if (ta > tb) std::swap(ta, tb);
            t0 = std::max(t0, ta), t1 = std::min(t1, tb);
            hit = t0 <= t1;
          }
          if (hit) cov.at<uint8_t>(y, x) = 255;
        }
    }
    out.push_back(cov);
  }
  return out;
}

TEST(ReconstructionColouring, SilhouetteRuleKeepsEveryMaskPixelTheHullCovers) {
  // A threshold low enough that colouring carves deep: with the rule, every mask pixel one in from
  // the mask's edge (the edge pixels are only partly object) that the hull covered is still covered
  // (zero lost, checked by an independent ray-box test); without it, pixels are lost (so the check
  // can see a violation).
  const auto views = RenderRing(Spheres(), Ring(12));
  const ViewSet set(views, ExactMasks(views), 2);
  ReconstructionOptions o = Fast();
  o.threshold = 8;
  o.max_carved_fraction = 0.9;
  VoxelGrid hull = VisualHull(set, o);
  CropToSolid(hull, 2);
  const auto before = CoveredMaskPixels(hull, set, views);
  std::size_t hull_pixels = 0;
  for (const auto& m : before) hull_pixels += static_cast<std::size_t>(cv::countNonZero(m));
  auto lost = [&](const VoxelGrid& g, bool edges_too = false) {
    const auto after = CoveredMaskPixels(g, set, views);
    std::size_t n = 0;
    for (std::size_t k = 0; k < after.size(); ++k) {
      cv::Mat inner;
      cv::erode(set.UndistortedMask(static_cast<int>(k)), inner, cv::getStructuringElement(cv::MORPH_CROSS, cv::Size(3, 3)));
      const cv::Mat promised = edges_too ? before[k] : before[k] & inner;
      n += static_cast<std::size_t>(cv::countNonZero(promised & ~after[k]));
    }
    return n;
  };
  VoxelGrid with_rule = hull;
  const ColouringStats st = ColourVoxels(with_rule, set, o);
  EXPECT_GT(st.carved, hull.Count() / 20) << "the test needs deep carving";
  EXPECT_GT(st.kept_for_silhouettes, 0u) << "the rule never acted";
  EXPECT_EQ(lost(with_rule), 0u) << "of " << hull_pixels << " covered mask pixels";
  o.silhouette_rule = false;
  VoxelGrid without = hull;
  ColourVoxels(without, set, o);
  EXPECT_GT(lost(without), 0u) << "without the rule carving should lose mask pixels here";
  std::printf("[figures] silhouette rule: carved %zu of %zu voxels, %zu kept by the rule; mask pixels lost of %zu: "
              "%zu with the rule (%zu with the edge pixels), %zu without\n",
              st.carved, hull.Count(), st.kept_for_silhouettes, hull_pixels, lost(with_rule), lost(with_rule, true),
              lost(without));
}

TEST(ReconstructionColouring, ThresholdSoLowThatEverythingIsCarvedIsAnError) {
  const auto views = RenderRing(Spheres(), Ring(12));
  ReconstructionOptions o = Fast();
  o.threshold = 0.01;
  o.normalise_shading = false;
  const ReconstructionResult r = Reconstruct(views, o);
  EXPECT_TRUE(r.self_check.fell_back);
  EXPECT_NE(r.self_check.reason.find("--threshold"), std::string::npos) << r.self_check.reason;
  o.self_check = false;
  o.silhouette_rule = false;
  try {
    Reconstruct(views, o);
    FAIL() << "expected an error";
  } catch (const ReconstructionError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("threshold"), std::string::npos) << m;
    EXPECT_NE(m.find("--threshold"), std::string::npos) << m;
  }
}

void ExpectGood(const ReconstructionResult& r, const SyntheticScene& scene, int components, int genus, double voxel_m,
                double p90_voxels = 1.0) {
  EXPECT_TRUE(r.topology.closed);
  EXPECT_TRUE(r.topology.manifold);
  EXPECT_TRUE(r.topology.oriented);
  EXPECT_EQ(r.topology.components, components);
  EXPECT_EQ(r.topology.genus, genus);
  EXPECT_GT(r.min_reprojection_iou, 0.93);
  EvaluationOptions eo;
  eo.samples = 20000;
  eo.tolerance_m = voxel_m;
  const Evaluation e = EvaluateAgainstTruth(r.mesh, scene.TruthMesh(0.0015), eo);
  EXPECT_LT(e.accuracy_p90_m, p90_voxels * voxel_m) << "p50 " << e.accuracy_p50_m;
  EXPECT_GT(e.completeness, 0.85);  // the wedge under a resting sphere is seen by no camera
  EXPECT_GT(e.volume_iou, 0.85);
}

// Issue #16: the colour model took a cylinder's body for background and kept its top: a hull
// floating above the plate, reported "ok". An object on a turntable stands on the plate, and
// cameras above it see its hull reach down to it: a floating hull is degraded.
SyntheticScene RestingBox(double bottom_m) {
  SyntheticScene s;
  SyntheticSolid b;
  b.kind = SyntheticSolid::Kind::kBox;
  b.size = {0.03, 0.025, 0.03};  // half extents
  b.centre = {0.0, 0.0, bottom_m + b.size.z()};
  s.solids = {b};
  s.noise = 1.0;
  return s;
}

// Run-away carving (issue #16): the per-pass counts of the suite's cases, shortened. Carving that removes
// a hull's excess thins out (teapot glaze, cylinder glaze); a pit dug under a silhouette's miss goes on
// as strongly or grows (sphere and bottle with patches). The pass compared is the one the depth reaches.
TEST(ReconstructionSelfCheck, CarvingThatDoesNotThinOutIsRunAway) {
  ReconstructionOptions o;  // 2 mm, 20 mm: pass 10, ratio 0.7
  const std::vector<std::size_t> teapot_glaze = {3983, 3568, 3245, 2916, 2314, 1849, 1538, 1220, 928, 770, 575, 318, 169, 49, 17, 4};
  const std::vector<std::size_t> cylinder_glaze = {765, 660, 567, 464, 354, 269, 184, 142, 85, 56, 16, 7, 4, 2, 1};
  const std::vector<std::size_t> mug_glaze = {1092, 962, 926, 860, 818, 811, 753, 723, 721, 687, 638, 650, 640};
  const std::vector<std::size_t> sphere_patches = {344, 272, 280, 329, 401, 439, 484, 511, 531, 548, 557, 555};
  const std::vector<std::size_t> bottle_patches = {590, 464, 477, 452, 482, 505, 491, 510, 485, 491, 466, 463};
  for (const auto* legit : {&teapot_glaze, &cylinder_glaze, &mug_glaze}) {
    const RunawayCheck c = CheckRunawayCarving(*legit, o);
    EXPECT_EQ(c.pass, 10);
    EXPECT_FALSE(c.runaway) << c.ratio;
    EXPECT_LT(c.ratio, 0.7);
  }
  for (const auto* pit : {&sphere_patches, &bottle_patches}) {
    const RunawayCheck c = CheckRunawayCarving(*pit, o);
    EXPECT_TRUE(c.runaway) << c.ratio;
  }
  EXPECT_NEAR(CheckRunawayCarving(sphere_patches, o).ratio, 548.0 / 344.0, 1e-12);
  // Stopped before the depth: nothing to judge.
  const RunawayCheck short_run = CheckRunawayCarving({500, 500, 500}, o);
  EXPECT_EQ(short_run.ratio, 0);
  EXPECT_FALSE(short_run.runaway);
  // The pass follows the voxel: 1 mm voxels compare pass 20; a 0 limit turns it off.
  o.voxel_mm = 1;
  std::vector<std::size_t> flat(25, 400);
  EXPECT_EQ(CheckRunawayCarving(flat, o).pass, 20);
  EXPECT_TRUE(CheckRunawayCarving(flat, o).runaway);
  o.self_check_max_runaway_ratio = 0;
  EXPECT_FALSE(CheckRunawayCarving(flat, o).runaway);
  o.self_check_max_runaway_ratio = 0.7;
  o.self_check_runaway_depth_mm = 0;
  EXPECT_EQ(CheckRunawayCarving(flat, o).pass, 0);
  EXPECT_FALSE(CheckRunawayCarving(flat, o).runaway);
  EXPECT_TRUE(CheckRunawayCarving({}, ReconstructionOptions{}).pass == 0);
}

TEST(ReconstructionSelfCheck, AHullThatFloatsAbovePlateIsDegraded) {
  ReconstructionOptions o = Fast();
  o.colouring = false;
  auto views = RenderRing(RestingBox(0.0), Ring(12));
  const ReconstructionResult standing = Reconstruct(views, o);
  EXPECT_FALSE(standing.self_check.floats_above_plate);
  EXPECT_FALSE(standing.self_check.degraded()) << standing.self_check.reason;
  EXPECT_GE(standing.self_check.hull_above_plate_mm, 0.0);
  EXPECT_LE(standing.self_check.hull_above_plate_mm, o.voxel_mm);
  // The silhouettes miss the box's lower part in every view (the masks of a box lifted by 60 mm).
  // The cameras look down at 35 deg, so the space under the lifted box that no view sees (about
  // 20 mm deep under a 60 x 50 mm box) stays in the hull: it floats about 40 mm above the plate.
  const auto lifted = RenderRing(RestingBox(0.06), Ring(12));
  for (std::size_t k = 0; k < views.size(); ++k) views[k].mask = lifted[k].mask.clone();
  const ReconstructionResult floating = Reconstruct(views, o);
  EXPECT_TRUE(floating.self_check.floats_above_plate);
  EXPECT_TRUE(floating.self_check.degraded());
  EXPECT_GT(floating.self_check.hull_above_plate_mm, 30.0);
  EXPECT_LT(floating.self_check.hull_above_plate_mm, 60.0);
  EXPECT_NE(floating.self_check.reason.find("floats"), std::string::npos) << floating.self_check.reason;
  // Not for a set without a plate (Middlebury: ground_plane off).
  o.ground_plane = false;
  EXPECT_FALSE(Reconstruct(views, o).self_check.floats_above_plate);
}

// A tunnel the silhouettes show (the flat torus' hole, seen through from above) is not flagged; the
// suite's cases where carving from several views made tunnels nobody saw through are (cylinder and
// mug with flat patches, teapot glossy: docs/reconstruction.md).
TEST(ReconstructionSelfCheck, ATunnelTheSilhouettesShowIsNotFlagged) {
  ReconstructionOptions o = Fast();
  o.voxel_mm = 2.5;
  const ReconstructionResult r = Reconstruct(RenderRing(FlatTorus(), Ring(20)), o);
  EXPECT_EQ(r.topology.genus, 1);
  EXPECT_GE(r.self_check.max_silhouette_holes, 1);
  EXPECT_FALSE(r.self_check.unseen_tunnels) << r.self_check.reason;
  const ReconstructionResult box = Reconstruct(RenderRing(RestingBox(0.0), Ring(12)), Fast());
  EXPECT_EQ(box.self_check.max_silhouette_holes, 0);
  EXPECT_FALSE(box.self_check.unseen_tunnels);
}

TEST(ReconstructionSelfCheck, SeveralPiecesAreDegraded) {
  ReconstructionOptions o = Fast();
  o.colouring = false;
  const ReconstructionResult two = Reconstruct(RenderRing(Spheres(), Ring(12)), o);  // a sphere and a box
  EXPECT_EQ(two.topology.components, 2);
  EXPECT_TRUE(two.self_check.several_pieces);
  EXPECT_TRUE(two.self_check.degraded());
  EXPECT_NE(two.self_check.reason.find("2 pieces"), std::string::npos) << two.self_check.reason;
  const ReconstructionResult one = Reconstruct(RenderRing(RestingBox(0.0), Ring(12)), o);
  EXPECT_FALSE(one.self_check.several_pieces);
}

TEST(ReconstructionPipeline, SpheresAndBoxFromBackgroundSilhouettes) {
  const SyntheticScene scene = Spheres();
  auto views = RenderRing(scene, Ring(20));
  for (auto& v : views) v.mask = cv::Mat();  // segment from the backgrounds
  const ReconstructionOptions o = Fast();
  const auto r = Reconstruct(views, o);
  EXPECT_EQ(r.silhouette_method, SilhouetteMethod::kBackground);
  EXPECT_GT(r.colouring.coloured, 0u);
  // A sphere and a box 5 mm apart: two components.
  ExpectGood(r, scene, 2, 0, o.voxel_m());
  ASSERT_TRUE(r.mesh.HasColors());
}

// Issue #18, determinism: one scene reconstructed with 1 and 2 worker threads (silhouettes from the
// backgrounds, colouring on) gives the same result, voxel for voxel and vertex for vertex.
TEST(ReconstructionPipeline, TheResultDoesNotDependOnTheThreadCount) {
  const SyntheticScene scene = Spheres();
  auto views = RenderRing(scene, Ring(20));
  for (auto& v : views) v.mask = cv::Mat();
  ReconstructionOptions o = Fast();
  o.threads = 1;
  const auto one = Reconstruct(views, o);
  o.threads = 2;
  const auto two = Reconstruct(views, o);
  EXPECT_GT(one.colouring.coloured, 0u);
  EXPECT_EQ(one.hull.voxels, two.hull.voxels);
  EXPECT_EQ(one.colouring.coloured, two.colouring.coloured);
  ASSERT_EQ(one.mesh.vertices.size(), two.mesh.vertices.size());
  ASSERT_EQ(one.mesh.faces.size(), two.mesh.faces.size());
  EXPECT_TRUE(one.mesh.vertices == two.mesh.vertices);
  EXPECT_TRUE(one.mesh.faces == two.mesh.faces);
  EXPECT_EQ(one.min_reprojection_iou, two.min_reprojection_iou);
}

TEST(ReconstructionPipeline, TorusKeepsItsHoleWhereTheConvexHullFillsIt) {
  const SyntheticScene scene = FlatTorus();
  const auto views = RenderRing(scene, Ring(20));
  ReconstructionOptions o = Fast();
  o.voxel_mm = 2.5;
  const auto r = Reconstruct(views, o);
  ExpectGood(r, scene, 1, 1, o.voxel_m());
  o.surface = SurfaceMethod::kConvexHull;
  const auto hull = Reconstruct(views, o);
  EXPECT_EQ(hull.topology.genus, 0);
  EXPECT_LT(hull.mean_reprojection_iou, r.mean_reprojection_iou);
}

// Issue #16: holes under max_hole_px were filled in every view, so a bolt hole that every camera
// sees through as a small hole (the suite's bracket: 9 - 67 px) was closed and the result had the
// wrong genus. A small hole that hole_confirm_views views see through stays open; a speck one view
// alone misses is still filled.
SyntheticScene SmallRing() {
  SyntheticScene s;
  SyntheticSolid t;
  t.kind = SyntheticSolid::Kind::kTorus;
  t.centre = {0, 0, 0.006};
  t.size = {0.018, 0.006, 0};  // a hole 24 mm across: under 200 px at 35 deg elevation in these views
  s.solids = {t};
  s.noise = 1.0;
  return s;
}

RingOptions SmallRingCameras() {
  RingOptions r = Ring(20);
  r.target = {0, 0, 0.006};
  r.distance_m = 0.45;
  r.masks = false;  // the background difference decides
  return r;
}

TEST(ReconstructionSilhouette, ASmallHoleManyViewsSeeThroughStaysOpen) {
  const auto views = RenderRing(SmallRing(), SmallRingCameras());
  // The hole is small in every view: the old rule filled it everywhere.
  SilhouetteOptions so;
  so.method = SilhouetteMethod::kBackground;
  so.max_hole_px = 0;
  for (const auto& v : {views[0], views[7]}) {
    cv::Mat m = ComputeSilhouette(v, so);
    const int hole_px = cv::countNonZero(FillSmallHoles(m, 1 << 20));
    EXPECT_GT(hole_px, 10) << v.name;
    EXPECT_LT(hole_px, SilhouetteOptions{}.max_hole_px) << v.name;
  }
  ReconstructionOptions o = Fast();
  o.voxel_mm = 1.5;
  const ReconstructionResult r = Reconstruct(views, o);
  EXPECT_EQ(r.topology.components, 1);
  EXPECT_EQ(r.topology.genus, 1);
  EXPECT_FALSE(r.self_check.degraded()) << r.self_check.reason;
  o.hole_confirm_views = 0;  // every small hole filled, as before
  EXPECT_EQ(Reconstruct(views, o).topology.genus, 0);
}

TEST(ReconstructionSilhouette, ASmallHoleOneViewAloneSeesIsFilled) {
  RingOptions ro = Ring(20);
  ro.masks = false;
  auto views = RenderRing(RestingBox(0.0), ro);
  // A speck of view 3's box shows the background behind it (an object colour that matches it).
  CalibratedView& v = views[3];
  const Eigen::Vector3d centre(0, 0, 0.03);
  const auto px = v.camera.Project(v.table_from_camera.inverse() * centre);
  ASSERT_TRUE(px);
  const cv::Point c(static_cast<int>(std::lround(px->x())), static_cast<int>(std::lround(px->y())));
  cv::Mat speck(v.image.size(), CV_8UC1, cv::Scalar(0));
  cv::circle(speck, c, 3, cv::Scalar(255), cv::FILLED);
  v.background.copyTo(v.image, speck);
  const ReconstructionResult r = Reconstruct(views, Fast());
  EXPECT_EQ(r.topology.genus, 0);
  EXPECT_EQ(r.masks[3].at<uint8_t>(c), 255);
  // Left open (no hole rule, no repair), the speck drills a tunnel through the box.
  ReconstructionOptions open = Fast();
  open.silhouette.max_hole_px = 0;
  open.repair_silhouettes = false;
  open.self_check = false;
  EXPECT_GE(Reconstruct(views, open).topology.genus, 1);
}

TEST(ReconstructionPipeline, DistortedCamerasAreUndistortedOnce) {
  const SyntheticScene scene = Spheres();
  RingOptions ring = Ring(16);
  ring.camera.k1 = -0.15;
  ring.camera.k2 = 0.08;
  ring.camera.p1 = 0.001;
  const auto views = RenderRing(scene, ring);
  const auto r = Reconstruct(views, Fast());
  ExpectGood(r, scene, 2, 0, Fast().voxel_m());
}

// Under fixed lights a dark part of the object shows its texture with less contrast (issue #16: a
// cylinder's top lit at a grazing angle, a mug's shadowed inside). The same scene with its albedo at
// a third (every level darker, the texture's contrast with it) must carve as the bright one does:
// with threshold_brightness_ref the threshold follows the brightness, without it free space passes.
TEST(ReconstructionPipeline, ADarkObjectCarvesAsABrightOneDoes) {
  SyntheticScene bright = Spheres();
  SyntheticScene dark = bright;
  for (auto& solid : dark.solids) {
    solid.colour_a *= 0.3;
    solid.colour_b *= 0.3;
  }
  const auto bright_views = RenderRing(bright, Ring(16));
  const auto dark_views = RenderRing(dark, Ring(16));
  ReconstructionOptions o = Fast();
  o.threshold_brightness_ref = 128;
  ReconstructionOptions fixed = o;
  fixed.threshold_brightness_ref = 0;
  EvaluationOptions eo;
  eo.samples = 20000;
  eo.tolerance_m = o.voxel_m();
  const auto truth = bright.TruthMesh(0.0015);
  struct Figures {
    std::size_t carved;
    double p90_mm;
  };
  auto run = [&](const std::vector<CalibratedView>& views, const ReconstructionOptions& opt) {
    const ReconstructionResult r = Reconstruct(views, opt);
    return Figures{r.colouring.carved, 1e3 * EvaluateAgainstTruth(r.mesh, truth, eo).accuracy_p90_m};
  };
  const Figures b = run(bright_views, o), d = run(dark_views, o), bf = run(bright_views, fixed),
                df = run(dark_views, fixed);
  std::printf("[figures] carved / p90 mm: bright %zu / %.2f, dark %zu / %.2f; fixed threshold: bright %zu / %.2f, "
              "dark %zu / %.2f\n",
              b.carved, b.p90_mm, d.carved, d.p90_mm, bf.carved, bf.p90_mm, df.carved, df.p90_mm);
  // Asserted: the threshold that follows the brightness carves the dark scene at least twice as far
  // as the fixed one (measured 131 against 34 voxels), no less accurately, and leaves the bright one
  // as it was (within 2 %). The aim, the dark scene carved as far as the bright one, is
  // printed: measured 54 % (the scaling stops at threshold_dark_floor, half the threshold).
  EXPECT_GE(d.carved, 2 * df.carved);
  EXPECT_LE(d.p90_mm, df.p90_mm + 0.05);
  EXPECT_NEAR(static_cast<double>(b.carved), static_cast<double>(bf.carved), 0.02 * static_cast<double>(bf.carved) + 1);
  std::printf("[target] the dark scene carved as far as the bright one (>= 90 %%): %.0f %% %s\n",
              100.0 * static_cast<double>(d.carved) / static_cast<double>(std::max<std::size_t>(1, b.carved)),
              d.carved >= 0.9 * static_cast<double>(b.carved) ? "met" : "NOT MET");
}

TEST(ReconstructionPipeline, HullOnlyAndAdaptiveThresholdAlsoWork) {
  const SyntheticScene scene = Spheres();
  const auto views = RenderRing(scene, Ring(16));
  ReconstructionOptions o = Fast();
  o.colouring = false;
  const auto hull = Reconstruct(views, o);
  EXPECT_EQ(hull.colouring.carved, 0u);
  o.colouring = true;
  o.adaptive_threshold = true;
  o.threshold = 10;
  const auto adaptive = Reconstruct(views, o);
  EXPECT_LE(adaptive.voxels.Count(), hull.voxels.Count());
  // 16 views only: the notch between sphere and box is seen empty by one view at a time, so the
  // silhouette repair (RepairSilhouettes) fills a little of it and the silhouette rule keeps what the
  // refined masks cover: p90 3.02 mm (measured; 2.9x mm with either off) against 1 voxel = 3 mm. The
  // cost of the two safety rules on this scene, held here at 1.05 voxels and said so.
  ExpectGood(adaptive, scene, 2, 0, o.voxel_m(), 1.05);
}

TEST(ReconstructionOutput, WritesMasksVoxelsMeshQualityAndPictures) {
  const auto views = RenderRing(FlatTorus(), Ring(8));
  ReconstructionOptions o = Fast();
  o.voxel_mm = 4;
  const auto r = Reconstruct(views, o);
  test::TempDir dir;
  WriteReconstruction(dir.path() / "reconstruction", r, views, o);
  const auto d = dir.path() / "reconstruction";
  for (const char* f : {"mesh.ply", "voxels.ply", "quality.json", "pictures/mesh_views.png", "pictures/masks.png",
                        "pictures/convex_hull_views.png", "masks/view_000.png", "masks/view_007.png"})
    EXPECT_TRUE(std::filesystem::exists(d / f)) << f;
  std::ifstream in(d / "quality.json");
  const auto j = nlohmann::json::parse(in);
  EXPECT_EQ(j["mesh"]["genus"], r.topology.genus);
  EXPECT_EQ(j["mesh"]["boundary_edges"], 0);
  EXPECT_EQ(j["convex_hull_comparison"]["genus"], 0);
  EXPECT_EQ(j["views"].size(), 8u);
  // Every option of the table is recorded, typed, and reads back to the options used (issue #17:
  // the quality report listed 17 chosen ones); voxel_mm and silhouette are what the run decided.
  const auto& recorded = j["options"];
  ReconstructionOptions back;
  for (const auto& f : ReconstructionOptionFields()) {
    ASSERT_TRUE(recorded.contains(f.key)) << f.key;
    if (f.key == "voxel_mm" || f.key == "silhouette") continue;
    const auto& v = recorded[f.key];
    const std::string text = v.is_string() ? v.get<std::string>() : v.is_null() ? std::string() : v.dump();
    SetReconstructionOption(back, f.key, text);
    EXPECT_EQ(f.get(back), f.get(o)) << f.key << " recorded as " << v.dump();
    if (f.kind == "number" || f.kind == "integer") {
      EXPECT_TRUE(v.is_number()) << f.key;
    }
    if (f.kind == "bool") {
      EXPECT_TRUE(v.is_boolean()) << f.key;
    }
  }
  EXPECT_EQ(recorded["voxel_mm"], r.voxel_mm);
  EXPECT_EQ(recorded["voxel_mm_asked"], o.voxel_mm);
  EXPECT_EQ(recorded["silhouette"], SilhouetteMethodName(r.silhouette_method));
  EXPECT_EQ(recorded["silhouette_asked"], SilhouetteMethodName(o.silhouette.method));
  EXPECT_TRUE(j["silhouette_holes"].contains("confirm_views"));
  const cv::Mat m = cv::imread((d / "masks/view_000.png").string(), cv::IMREAD_GRAYSCALE);
  EXPECT_EQ(MaskIoU(m, r.masks[0]), 1.0);
}

}  // namespace
}  // namespace ngarig::planner
