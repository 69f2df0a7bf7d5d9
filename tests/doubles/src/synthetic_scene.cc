#include "ngarig/planner/synthetic_scene.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numbers>
#include <random>

#include "ngarig/planner/mesh_preview.h"
#include "ngarig/planner/voxel_surface.h"
#include <tbb/parallel_for.h>

namespace ngarig::planner {
namespace {

double SolidDistance(const SyntheticSolid& s, const Eigen::Vector3d& p) {
  const Eigen::Vector3d q = p - s.centre;
  switch (s.kind) {
    case SyntheticSolid::Kind::kSphere: return q.norm() - s.size.x();
    case SyntheticSolid::Kind::kBox: {
      const Eigen::Vector3d d = q.cwiseAbs() - s.size;
      return d.cwiseMax(0.0).norm() + std::min(d.maxCoeff(), 0.0);
    }
    case SyntheticSolid::Kind::kTorus: {
      const Eigen::Vector2d t(std::hypot(q.x(), q.y()) - s.size.x(), q.z());
      return t.norm() - s.size.y();
    }
  }
  return 1e9;
}

double BoundingRadius(const SyntheticSolid& s) {
  switch (s.kind) {
    case SyntheticSolid::Kind::kSphere: return s.size.x();
    case SyntheticSolid::Kind::kBox: return s.size.norm();
    case SyntheticSolid::Kind::kTorus: return s.size.x() + s.size.y();
  }
  return 0;
}

Eigen::Vector3d Albedo(const SyntheticSolid& s, const Eigen::Vector3d& p) {
  if (s.texture_m <= 0) return s.colour_a;
  const Eigen::Vector3d q = p / s.texture_m;
  if (s.checker) {
    const long k = static_cast<long>(std::floor(q.x())) + static_cast<long>(std::floor(q.y())) +
                   static_cast<long>(std::floor(q.z()));
    return (k & 1) ? s.colour_a : s.colour_b;
  }
  // Smooth blobs: a product of sines (period ~2 texture_m) plus a finer ripple.
  const double t = 0.5 + 0.5 * std::sin(std::numbers::pi * q.x() + 0.3) * std::sin(std::numbers::pi * q.y() + 1.1) *
                             std::sin(std::numbers::pi * q.z() + 0.7);
  const double ripple = 0.9 + 0.1 * std::sin(2.3 * std::numbers::pi * (q.x() + q.y() - q.z()));
  return (s.colour_a + (s.colour_b - s.colour_a) * t) * ripple;
}

uint8_t Encode(double linear, double noise) {
  const float c = LinearToSrgb8(static_cast<float>(linear));
  return static_cast<uint8_t>(std::clamp(std::lround(c + noise), 0L, 255L));
}

}  // namespace

double SyntheticScene::Distance(const Eigen::Vector3d& p) const {
  double d = std::numeric_limits<double>::infinity();
  for (const auto& s : solids) d = std::min(d, SolidDistance(s, p));
  if (plate) d = std::max(d, -p.z());
  return d;
}

TriangleMesh SyntheticScene::TruthMesh(double step) const {
  Eigen::AlignedBox3d box;
  for (const auto& s : solids) {
    const double r = BoundingRadius(s);
    box.extend(s.centre - Eigen::Vector3d::Constant(r));
    box.extend(s.centre + Eigen::Vector3d::Constant(r));
  }
  if (box.isEmpty()) return {};
  box.min().array() -= 3 * step;
  box.max().array() += 3 * step;
  const Eigen::Vector3i n = (box.sizes() / step).array().ceil().cast<int>() + 1;
  std::vector<float> field(static_cast<std::size_t>(n.prod()));
  tbb::parallel_for(0, n.z(), [&](int z) {
    for (int y = 0; y < n.y(); ++y)
      for (int x = 0; x < n.x(); ++x)
        field[static_cast<std::size_t>(x) + static_cast<std::size_t>(n.x()) * (static_cast<std::size_t>(y) + static_cast<std::size_t>(n.y()) * static_cast<std::size_t>(z))] =
            static_cast<float>(-Distance(box.min() + step * Eigen::Vector3d(x, y, z)));
  });
  return MarchingCubes(field, n, box.min(), step, 0.0f);
}

std::vector<Eigen::Isometry3d> RingPoses(const RingOptions& o) {
  std::vector<Eigen::Isometry3d> poses;
  const double el = o.elevation_deg * std::numbers::pi / 180;
  for (int k = 0; k < o.views; ++k) {
    const double az = 2 * std::numbers::pi * k / o.views;
    const Eigen::Vector3d eye =
        o.target + o.distance_m * Eigen::Vector3d(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el));
    poses.push_back(LookAt(eye, o.target));
  }
  return poses;
}

CalibratedView RenderView(const SyntheticScene& scene, const calib::CameraIntrinsics& camera,
                          const Eigen::Isometry3d& table_from_camera, bool background, bool mask) {
  CalibratedView v;
  v.camera = camera;
  v.table_from_camera = table_from_camera;
  v.image = cv::Mat(camera.height_px, camera.width_px, CV_8UC3);
  if (background) v.background = cv::Mat(camera.height_px, camera.width_px, CV_8UC3);
  if (mask) v.mask = cv::Mat(camera.height_px, camera.width_px, CV_8UC1);
  Eigen::Vector3d bc = Eigen::Vector3d::Zero();
  double br = 0;
  {
    Eigen::AlignedBox3d box;
    for (const auto& s : scene.solids) {
      const double r = BoundingRadius(s);
      box.extend(s.centre - Eigen::Vector3d::Constant(r));
      box.extend(s.centre + Eigen::Vector3d::Constant(r));
    }
    if (!box.isEmpty()) {
      bc = box.center();
      br = 0.5 * box.sizes().norm() + 1e-3;
    }
  }
  const Eigen::Vector3d light = scene.light_dir.normalized();
  const Eigen::Vector3d o = table_from_camera.translation();
  const Eigen::Matrix3d R = table_from_camera.linear();
  const uint64_t seed = scene.seed ^ (static_cast<uint64_t>(std::hash<double>{}(o.x() * 1e6 + o.y() * 1e3 + o.z())));
  tbb::parallel_for(0, camera.height_px, [&](int y) {
    std::mt19937_64 rng(seed + static_cast<uint64_t>(y) * 7919u);
    std::normal_distribution<double> N(0.0, 1.0);
    auto* img = v.image.ptr<cv::Vec3b>(y);
    for (int x = 0; x < camera.width_px; ++x) {
      const Eigen::Vector3d d = (R * camera.Unproject(Eigen::Vector2d(x, y))).normalized();
      // The plate and the empty scene.
      Eigen::Vector3d bg = scene.background;
      double t_plate = std::numeric_limits<double>::infinity();
      if (scene.plate && d.z() < 0 && o.z() > 0) {
        const double t = -o.z() / d.z();
        const Eigen::Vector3d p = o + t * d;
        if (p.head<2>().norm() <= scene.plate_radius_m) {
          t_plate = t;
          bg = scene.plate_colour * (scene.ambient + (1 - scene.ambient) * std::max(0.0, light.z()));
        }
      }
      Eigen::Vector3d col = bg;
      bool hit = false;
      if (br > 0) {
        // Sphere tracing inside the bounding sphere.
        const Eigen::Vector3d oc = o - bc;
        const double b = oc.dot(d), c = oc.squaredNorm() - br * br, disc = b * b - c;
        if (disc > 0) {
          double t = std::max(0.0, -b - std::sqrt(disc));
          const double t_end = std::min(-b + std::sqrt(disc), t_plate);
          for (int it = 0; it < 400 && t < t_end; ++it) {
            const Eigen::Vector3d p = o + t * d;
            double dist = std::numeric_limits<double>::infinity();
            for (const auto& s : scene.solids) dist = std::min(dist, SolidDistance(s, p));
            if (dist < 2e-6) {
              hit = p.z() >= 0 || !scene.plate;
              if (hit) {
                const double e = 1e-5;
                Eigen::Vector3d n;
                for (int k = 0; k < 3; ++k) {
                  Eigen::Vector3d dp = Eigen::Vector3d::Zero();
                  dp[k] = e;
                  double a1 = 1e9, a2 = 1e9;
                  for (const auto& s : scene.solids) {
                    a1 = std::min(a1, SolidDistance(s, p + dp));
                    a2 = std::min(a2, SolidDistance(s, p - dp));
                  }
                  n[k] = a1 - a2;
                }
                n.normalize();
                const SyntheticSolid* nearest = &scene.solids.front();
                double best = 1e9;
                for (const auto& s : scene.solids)
                  if (const double ds = SolidDistance(s, p); ds < best) {
                    best = ds;
                    nearest = &s;
                  }
                col = Albedo(*nearest, p) * (scene.ambient + (1 - scene.ambient) * std::max(0.0, n.dot(light)));
              }
              break;
            }
            t += std::max(dist, 1e-6);
          }
        }
      }
      const double n0 = scene.noise > 0 ? scene.noise * N(rng) : 0.0;
      const double n1 = scene.noise > 0 ? scene.noise * N(rng) : 0.0;
      const double n2 = scene.noise > 0 ? scene.noise * N(rng) : 0.0;
      img[x] = cv::Vec3b(Encode(col.z(), n0), Encode(col.y(), n1), Encode(col.x(), n2));
      if (background) {
        // The empty scene is a separate exposure: its own noise.
        const double m0 = scene.noise > 0 ? scene.noise * N(rng) : 0.0;
        const double m1 = scene.noise > 0 ? scene.noise * N(rng) : 0.0;
        const double m2 = scene.noise > 0 ? scene.noise * N(rng) : 0.0;
        v.background.at<cv::Vec3b>(y, x) = cv::Vec3b(Encode(bg.z(), m0), Encode(bg.y(), m1), Encode(bg.x(), m2));
      }
      if (mask) v.mask.at<uint8_t>(y, x) = hit ? 255 : 0;
    }
  });
  return v;
}

std::vector<CalibratedView> RenderRing(const SyntheticScene& scene, const RingOptions& o) {
  std::vector<CalibratedView> views;
  const auto poses = RingPoses(o);
  for (std::size_t k = 0; k < poses.size(); ++k) {
    views.push_back(RenderView(scene, o.camera, poses[k], o.backgrounds, o.masks));
    char name[32];
    std::snprintf(name, sizeof name, "view_%03zu", k);
    views.back().name = name;
  }
  return views;
}

}  // namespace ngarig::planner
