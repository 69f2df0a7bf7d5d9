// The reconstruction suite's ground-truth objects (sim/objects.h): every built-in shape is a closed,
// oriented 2-manifold of the declared genus, one component, standing on the plate (lowest point at
// z = 0) and centred on the turntable axis; materials map to the renderer's options; every material
// renders the object (it differs from the empty turntable) with the colours it promises.
#include <gtest/gtest.h>

#include <cmath>
#include <memory>
#include <opencv2/imgproc.hpp>

#include "ngarig/planner/mesh.h"
#include "ngarig/sim/objects.h"
#include "ngarig/sim/render.h"
#include "ngarig/test/support.h"

namespace ngarig::sim {
namespace {

TEST(SuiteObjects, EveryBuiltInShapeIsAClosedManifoldOfItsGenusStandingOnThePlate) {
  const auto names = BuiltInObjectNames();
  ASSERT_GE(names.size(), 10u);
  for (const auto& name : names) {
    SCOPED_TRACE(name);
    const SuiteObject o = MakeSuiteObject(name, {}, 0.002);  // coarse: the topology must hold at any step
    const planner::MeshTopology t = planner::AnalyzeTopology(o.mesh);
    EXPECT_TRUE(t.closed && t.manifold && t.oriented) << t.boundary_edges << " boundary, " << t.nonmanifold_edges
                                                      << " non-manifold edges";
    EXPECT_EQ(t.components, 1);
    EXPECT_EQ(t.genus, o.genus);
    EXPECT_GT(planner::SignedVolume(o.mesh), 0);
    const Eigen::AlignedBox3d b = planner::BoundingBox(o.mesh);
    EXPECT_NEAR(b.min().z(), 0.0, 1e-4);
    EXPECT_LT(std::abs(b.center().x()), 0.02);  // the mug's handle moves its box centre off the axis
    EXPECT_LT(std::abs(b.center().y()), 0.005);
    EXPECT_LT(b.sizes().maxCoeff(), 0.36);  // inside the tag ring on the plate (the widest, ~0.354 m, diagonal)
    EXPECT_FALSE(o.description.empty());
  }
}

TEST(SuiteObjects, FinerMeshesKeepTheTopologyAndConvergeInVolume) {
  for (const char* name : {"mug", "bracket", "torus"}) {
    SCOPED_TRACE(name);
    const SuiteObject a = MakeSuiteObject(name, {}, 0.002), b = MakeSuiteObject(name, {}, 0.001);
    EXPECT_EQ(planner::AnalyzeTopology(b.mesh).genus, a.genus);
    const double va = planner::SignedVolume(a.mesh), vb = planner::SignedVolume(b.mesh);
    EXPECT_NEAR(va / vb, 1.0, 0.03);
  }
}

TEST(SuiteObjects, AnalyticVolumesMatch) {
  // A cylinder r 38 mm, h 100 mm with 2 mm rounded edges: pi r^2 h less the rounding (< 1 %).
  const double v = planner::SignedVolume(MakeSuiteObject("cylinder", {}, 0.001).mesh);
  const double ideal = M_PI * 0.038 * 0.038 * 0.100;
  EXPECT_NEAR(v / ideal, 1.0, 0.015);
  // A torus R 45, r 16 mm: 2 pi^2 R r^2.
  const double t = planner::SignedVolume(MakeSuiteObject("torus", {}, 0.001).mesh);
  EXPECT_NEAR(t / (2 * M_PI * M_PI * 0.045 * 0.016 * 0.016), 1.0, 0.015);
}

TEST(SuiteObjects, UnknownNamesAndMaterialsAreRefusedByName) {
  EXPECT_THROW(MakeSuiteObject("spaceship"), std::invalid_argument);
  ObjectOptions o;
  EXPECT_THROW(ApplyMaterial("velvet", o), std::invalid_argument);
  EXPECT_THROW(MakeSuiteObject("ycb-banana"), std::invalid_argument);  // needs the YCB folder
}

TEST(SuiteObjects, MaterialsRenderTheObjectInTheirColours) {
  const SuiteObject obj = MakeSuiteObject("cylinder", {}, 0.002);
  RigConfig base;
  base.quality.samples = 2;
  base.quality.threads = 0;
  base.sensor.noise = false;
  auto empty = std::make_shared<const Scene>(base, planner::TriangleMesh{});
  const cv::Mat bg = Renderer(empty).Expose(Renderer(empty).RenderBackground(0).radiance, 1);
  for (const auto& m : SuiteMaterialNames()) {
    if (!MaterialApplies(m, obj)) continue;
    SCOPED_TRACE(m);
    RigConfig rig = base;
    ApplyMaterial(m, rig.object);
    const Renderer r(std::make_shared<const Scene>(rig, obj.mesh));
    const LinearFrame f = r.RenderLinear(0);
    const cv::Mat img = r.Expose(f.radiance, 1), mask = Renderer::Mask(f.coverage);
    ASSERT_GT(cv::countNonZero(mask), 2000);
    // Colour spread over the object's pixels: patches and smooth colour vary, glossy and dark do not
    // (but for shading and highlights).
    cv::Scalar mean, sd;
    cv::meanStdDev(img, mean, sd, mask);
    const double hue_spread = sd[0] + sd[1] + sd[2];
    if (m == "patches" || m == "smooth" || m == "glaze") {
      EXPECT_GT(hue_spread, 20) << mean;
    }
    if (m == "dark") {
      EXPECT_LT(mean[0] + mean[1] + mean[2], 3 * 70) << mean;  // the plate is ~67 (sRGB)
    }
    // The object is there: most of its pixels differ from the empty turntable.
    cv::Mat diff;
    cv::absdiff(img, bg, diff);
    cv::Mat gray;
    cv::cvtColor(diff, gray, cv::COLOR_BGR2GRAY);
    EXPECT_GT(cv::countNonZero((gray > 10) & mask), cv::countNonZero(mask) / 2);
  }
}

}  // namespace
}  // namespace ngarig::sim
