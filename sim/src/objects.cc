// The ground-truth object suite (objects.h): signed distance fields meshed by marching cubes, the
// built-in teapot, the YCB meshes; and the materials.
#include "ngarig/sim/objects.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <numbers>
#include <stdexcept>

#include "ngarig/planner/marching_cubes.h"
#include "ngarig/planner/mesh_io.h"
#include "ngarig/sim/teapot.h"

namespace ngarig::sim {
namespace {

using V3 = Eigen::Vector3d;
using Sdf = std::function<double(const V3&)>;  // negative inside, metres

double Len2(double a, double b) { return std::sqrt(a * a + b * b); }

// A box of half extents h centred at c, edges rounded by r.
double RoundBox(const V3& p, const V3& c, const V3& h, double r) {
  const V3 q = (p - c).cwiseAbs() - (h - V3::Constant(r));
  return q.cwiseMax(0.0).norm() + std::min(q.maxCoeff(), 0.0) - r;
}
// A cylinder about the z axis through (cx, cy), radius R, z in [z0, z1], edges rounded by r.
double RoundCylinder(const V3& p, double cx, double cy, double R, double z0, double z1, double r) {
  const double dr = Len2(p.x() - cx, p.y() - cy) - (R - r);
  const double dz = std::abs(p.z() - 0.5 * (z0 + z1)) - (0.5 * (z1 - z0) - r);
  return std::min(std::max(dr, dz), 0.0) + Len2(std::max(dr, 0.0), std::max(dz, 0.0)) - r;
}
// A cylinder along the x axis through (y, z) = (cy, cz), radius R, x in [x0, x1] (sharp edges).
double CylinderX(const V3& p, double cy, double cz, double R, double x0, double x1) {
  const double dr = Len2(p.y() - cy, p.z() - cz) - R;
  const double dx = std::abs(p.x() - 0.5 * (x0 + x1)) - 0.5 * (x1 - x0);
  return std::min(std::max(dr, dx), 0.0) + Len2(std::max(dr, 0.0), std::max(dx, 0.0));
}
// Inigo Quilez's exact capped cone about z: bottom radius r1 at z0, top radius r2 at z1.
double CappedCone(const V3& p, double z0, double z1, double r1, double r2) {
  const double h = 0.5 * (z1 - z0);
  const Eigen::Vector2d q(Len2(p.x(), p.y()), p.z() - 0.5 * (z0 + z1));
  const Eigen::Vector2d k1(r2, h), k2(r2 - r1, 2 * h);
  const Eigen::Vector2d ca(q.x() - std::min(q.x(), q.y() < 0 ? r1 : r2), std::abs(q.y()) - h);
  const Eigen::Vector2d cb = q - k1 + k2 * std::clamp((k1 - q).dot(k2) / k2.squaredNorm(), 0.0, 1.0);
  const double s = (cb.x() < 0 && ca.y() < 0) ? -1.0 : 1.0;
  return s * std::sqrt(std::min(ca.squaredNorm(), cb.squaredNorm()));
}
// A surface of revolution about z: radius radius(z) for z in [0, height] (a conservative distance:
// sign-exact, magnitude within the profile's slope).
double Revolve(const V3& p, const std::function<double(double)>& radius, double height) {
  const double z = std::clamp(p.z(), 0.0, height);
  const double dr = Len2(p.x(), p.y()) - radius(z);
  const double dz = std::max(-p.z(), p.z() - height);
  return std::min(std::max(dr, dz), 0.0) + Len2(std::max(dr, 0.0), std::max(dz, 0.0));
}

planner::TriangleMesh MeshSdf(const Sdf& f, const Eigen::AlignedBox3d& box, double step) {
  const Eigen::AlignedBox3d b(box.min() - V3::Constant(2 * step), box.max() + V3::Constant(2 * step));
  const Eigen::Vector3i n = ((b.sizes() / step).array().ceil().cast<int>() + 1).matrix();
  std::vector<float> field(static_cast<std::size_t>(n.x()) * n.y() * n.z());
  for (int z = 0; z < n.z(); ++z)
    for (int y = 0; y < n.y(); ++y)
      for (int x = 0; x < n.x(); ++x) {
        const V3 p = b.min() + step * V3(x, y, z);
        // Inside is field >= 0: the negated distance. Below the plate (z < 0) the field is far outside,
        // so every solid standing on it is closed by a flat base that hugs the grid plane z = 0.
        const double d = p.z() < -0.5 * step ? -1.0 : -f(p);
        field[static_cast<std::size_t>(x) + static_cast<std::size_t>(n.x()) * (y + static_cast<std::size_t>(n.y()) * z)] =
            static_cast<float>(d);
      }
  return planner::MarchingCubes(field, n, b.min(), step, 0.0f);
}

struct Shape {
  const char* name;
  const char* description;
  int genus;
  Eigen::AlignedBox3d box;
  Sdf sdf;
};

std::vector<Shape> Shapes() {
  using B = Eigen::AlignedBox3d;
  std::vector<Shape> s;
  s.push_back({"box", "rounded box 70 x 50 x 110 mm: flat faces, sharp silhouette edges", 0,
               B(V3(-0.036, -0.026, 0), V3(0.036, 0.026, 0.111)),
               [](const V3& p) { return RoundBox(p, V3(0, 0, 0.055), V3(0.035, 0.025, 0.055), 0.003); }});
  s.push_back({"cylinder", "cylinder r 38 mm, h 100 mm: the hull's best case", 0,
               B(V3(-0.039, -0.039, 0), V3(0.039, 0.039, 0.101)),
               [](const V3& p) { return RoundCylinder(p, 0, 0, 0.038, -0.01, 0.100, 0.002); }});
  s.push_back({"sphere", "sphere r 45 mm cut flat at its foot: a convex, curved top seen obliquely", 0,
               B(V3(-0.046, -0.046, 0), V3(0.046, 0.046, 0.086)),
               [](const V3& p) { return (p - V3(0, 0, 0.040)).norm() - 0.045; }});
  s.push_back({"cone", "frustum r 50 -> 15 mm over 90 mm", 0, B(V3(-0.051, -0.051, 0), V3(0.051, 0.051, 0.091)),
               [](const V3& p) { return CappedCone(p, -0.01, 0.090, 0.0511, 0.015); }});
  s.push_back({"torus", "flat torus R 45 mm, tube r 16 mm: a hole seen from above (genus 1)", 1,
               B(V3(-0.062, -0.062, 0), V3(0.062, 0.062, 0.033)),
               [](const V3& p) { return Len2(Len2(p.x(), p.y()) - 0.045, p.z() - 0.016) - 0.016; }});
  s.push_back({"mug", "mug r 40 mm, h 100 mm, open cavity 7 mm walls, C handle (genus 1)", 1,
               B(V3(-0.073, -0.041, 0), V3(0.041, 0.041, 0.101)), [](const V3& p) {
                 const double body = RoundCylinder(p, 0, 0, 0.040, -0.01, 0.100, 0.0015);
                 const V3 c(-0.036, 0, 0.052);
                 const double handle =
                     std::max(Len2(Len2(p.x() - c.x(), p.z() - c.z()) - 0.030, p.y()) - 0.0065, p.x() - c.x());
                 const double cavity = RoundCylinder(p, 0, 0, 0.034, 0.007, 0.2, 0.003);
                 return std::max(std::min(body, handle), -cavity);
               }});
  s.push_back({"bottle", "bottle r 34 mm, shoulder, neck r 13 mm, 195 mm tall", 0,
               B(V3(-0.035, -0.035, 0), V3(0.035, 0.035, 0.196)), [](const V3& p) {
                 auto radius = [](double z) {
                   if (z < 0.115) return 0.034;
                   if (z < 0.160) {
                     const double t = (z - 0.115) / 0.045;
                     return 0.013 + 0.021 * 0.5 * (1 + std::cos(std::numbers::pi * t));
                   }
                   return z > 0.186 ? 0.015 : 0.013;  // a lip at the top
                 };
                 return Revolve(p, radius, 0.195);
               }});
  s.push_back({"plate", "thin upright plate 120 x 8 x 100 mm: a wall 4 voxels thick", 0,
               B(V3(-0.061, -0.005, 0), V3(0.061, 0.005, 0.101)),
               [](const V3& p) { return RoundBox(p, V3(0, 0, 0.045), V3(0.060, 0.004, 0.055), 0.0015); }});
  s.push_back({"bracket", "L bracket 100 x 60 mm, 10 mm thick, a hole through each leg (genus 2)", 2,
               B(V3(-0.051, -0.031, 0), V3(0.051, 0.031, 0.081)), [](const V3& p) {
                 const double base = RoundBox(p, V3(0, 0, 0.0), V3(0.050, 0.030, 0.010), 0.001);
                 const double upright = RoundBox(p, V3(-0.045, 0, 0.040), V3(0.005, 0.030, 0.040), 0.001);
                 const double hole_up = CylinderX(p, 0, 0.050, 0.013, -0.06, -0.03);
                 const double hole_base = RoundCylinder(p, 0.018, 0, 0.015, -0.01, 0.02, 0.0);
                 return std::max(std::min(base, upright), -std::min(hole_up, hole_base));
               }});
  s.push_back({"frame", "upright square frame 90 x 90 x 12 mm, 56 mm window (genus 1, seen edge-on by some views)", 1,
               B(V3(-0.046, -0.007, 0), V3(0.046, 0.007, 0.091)), [](const V3& p) {
                 const double outer = RoundBox(p, V3(0, 0, 0.040), V3(0.045, 0.006, 0.050), 0.001);
                 const double window = RoundBox(p, V3(0, 0, 0.045), V3(0.028, 0.05, 0.028), 0.002);
                 return std::max(outer, -window);
               }});
  s.push_back({"dumbbell", "two spheres r 30 mm on a bar r 12 mm, standing (concave waist)", 0,
               B(V3(-0.031, -0.031, 0), V3(0.031, 0.031, 0.161)), [](const V3& p) {
                 const double a = (p - V3(0, 0, 0.026)).norm() - 0.030;
                 const double b = (p - V3(0, 0, 0.130)).norm() - 0.030;
                 const double bar = RoundCylinder(p, 0, 0, 0.012, 0.02, 0.14, 0.0);
                 return std::min(std::min(a, b), bar);
               }});
  return s;
}

const char* const kYcb[][3] = {{"ycb-banana", "YcbBanana", "YCB banana (textured)"},
                               {"ycb-drill", "YcbPowerDrill", "YCB power drill (textured)"},
                               {"ycb-mustard", "YcbMustardBottle", "YCB mustard bottle"},
                               {"ycb-soup-can", "YcbTomatoSoupCan", "YCB tomato soup can"},
                               {"ycb-cracker-box", "YcbCrackerBox", "YCB cracker box"}};

}  // namespace

std::vector<std::string> BuiltInObjectNames() {
  std::vector<std::string> n;
  for (const auto& s : Shapes()) n.emplace_back(s.name);
  n.emplace_back("teapot");
  return n;
}

std::vector<std::string> YcbObjectNames(const std::filesystem::path& ycb_dir) {
  std::vector<std::string> n;
  if (ycb_dir.empty()) return n;
  for (const auto& y : kYcb)
    if (std::filesystem::exists(ycb_dir / y[1] / "textured_simple_reoriented.obj")) n.emplace_back(y[0]);
  return n;
}

SuiteObject MakeSuiteObject(const std::string& name, const std::filesystem::path& ycb_dir, double step) {
  if (!(step > 1e-4 && step <= 0.01)) throw std::invalid_argument("suite object: mesh step must be 0.1..10 mm");
  SuiteObject o;
  o.name = name;
  if (name == "teapot") {
    o.description = "the built-in Utah teapot, body r 110 mm (the paper's object, genus 1)";
    o.mesh = MakeTeapot();
    o.genus = 1;
    return o;
  }
  for (const auto& s : Shapes()) {
    if (name != s.name) continue;
    o.description = s.description;
    o.genus = s.genus;
    o.mesh = MeshSdf(s.sdf, s.box, step);
    return o;
  }
  for (const auto& y : kYcb) {
    if (name != y[0]) continue;
    if (ycb_dir.empty()) throw std::invalid_argument("suite object '" + name + "' needs the YCB folder (--ycb DIR)");
    const auto file = ycb_dir / y[1] / "textured_simple_reoriented.obj";
    if (!std::filesystem::exists(file)) throw std::invalid_argument("suite object '" + name + "': no " + file.string());
    o.description = y[2];
    o.mesh = planner::LoadMesh(file);
    // Stand it on the plate, centred on the axis (the files are in metres, z up).
    const Eigen::AlignedBox3d b = planner::BoundingBox(o.mesh);
    Eigen::Affine3d t = Eigen::Affine3d::Identity();
    t.translation() = V3(-b.center().x(), -b.center().y(), -b.min().z());
    planner::Transform(o.mesh, t);
    const planner::MeshTopology top = planner::AnalyzeTopology(o.mesh);
    o.genus = top.genus >= 0 ? top.genus : 0;
    o.components = std::max(1, top.components);
    if (top.genus < 0) o.notes = "mesh not a closed oriented manifold: topology taken as genus 0";
    return o;
  }
  throw std::invalid_argument("unknown suite object '" + name + "' (built in: box, cylinder, sphere, cone, torus, mug, "
                              "bottle, plate, bracket, frame, dumbbell, teapot; ycb-* with a YCB folder)");
}

std::vector<std::string> SuiteMaterialNames() { return {"glaze", "smooth", "patches", "glossy", "texture", "dark"}; }

bool MaterialApplies(const std::string& material, const SuiteObject& object) {
  if (material == "texture") return object.mesh.HasUvs() && !object.mesh.texture_path.empty();
  return true;
}

void ApplyMaterial(const std::string& material, ObjectOptions& o) {
  o.specular = 0.18;
  o.shininess = 40;
  if (material == "glaze") {
    o.material = "ceramic";
  } else if (material == "smooth") {
    o.material = "smooth";
    o.specular = 0.10;
  } else if (material == "patches") {
    o.material = "patches";
    o.specular = 0.10;
  } else if (material == "glossy") {
    o.material = "uniform";
    o.color = Eigen::Vector3d(0.66, 0.64, 0.58);
    o.specular = 0.65;
    o.shininess = 250;
  } else if (material == "texture") {
    o.material = "texture";
    o.specular = 0.08;
  } else if (material == "dark") {
    o.material = "uniform";
    o.color = Eigen::Vector3d(0.09, 0.085, 0.08);
    o.specular = 0.05;
    o.shininess = 20;
  } else {
    throw std::invalid_argument("unknown suite material '" + material +
                                "' (glaze, smooth, patches, glossy, texture, dark)");
  }
}

}  // namespace ngarig::sim
