#include "ngarig/sim/rig.h"
#include "ngarig/util/option_table.h"
#include "ngarig/util/units.h"

#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <numbers>
#include <set>

namespace ngarig::sim {
namespace {

using nlohmann::json;
constexpr double kDeg = util::kRadPerDeg;  // ngarig/util/units.h

Eigen::Vector3d Dir(double azimuth_deg, double elevation_deg) {
  const double a = azimuth_deg * kDeg, e = elevation_deg * kDeg;
  return {std::cos(e) * std::cos(a), std::cos(e) * std::sin(a), std::sin(e)};
}

[[noreturn]] void Bad(const std::string& field, const std::string& why) {
  throw calib::InputError("rig: " + field + " " + why);
}
void Range(const std::string& field, double v, double lo, double hi) {
  // Shortest round-trip text: "1..100000, got -3", not "1.000000..100000.000000, got -3.000000".
  auto text = [](double x) { return util::FormatOptionNumber(x); };
  if (!(v >= lo && v <= hi)) Bad(field, "must be in " + text(lo) + ".." + text(hi) + ", got " + text(v));
}
void Color(const std::string& field, const Eigen::Vector3d& c) {
  for (int k = 0; k < 3; ++k)
    if (!(c[k] >= 0 && c[k] <= 1)) Bad(field, "components must be in 0..1 (linear RGB)");
}

// Strict reader of one JSON object.
class Obj {
 public:
  Obj(const json& j, std::string where) : j_(j), where_(std::move(where)) {
    if (!j_.is_object()) throw calib::InputError(where_ + ": expected an object");
  }
  void Known(std::initializer_list<const char*> keys) const {
    std::set<std::string> k(keys.begin(), keys.end());
    for (auto it = j_.begin(); it != j_.end(); ++it)
      if (!k.count(it.key())) {
        std::string list;
        for (const auto& s : k) list += (list.empty() ? "" : ", ") + s;
        throw calib::InputError(where_ + ": unknown field '" + it.key() + "' (known: " + list + ")");
      }
  }
  bool Has(const char* k) const { return j_.contains(k); }
  const json& At(const char* k) const { return j_.at(k); }
  std::string Where(const char* k) const { return where_ + "." + k; }
  void Get(const char* k, double& v) const {
    if (!Has(k)) return;
    if (!j_[k].is_number()) throw calib::InputError(Where(k) + " must be a number");
    v = j_[k].get<double>();
  }
  void Get(const char* k, int& v) const {
    if (!Has(k)) return;
    if (!j_[k].is_number_integer()) throw calib::InputError(Where(k) + " must be an integer");
    v = j_[k].get<int>();
  }
  void Get(const char* k, uint64_t& v) const {
    if (!Has(k)) return;
    if (!j_[k].is_number_unsigned()) throw calib::InputError(Where(k) + " must be a non-negative integer");
    v = j_[k].get<uint64_t>();
  }
  void Get(const char* k, bool& v) const {
    if (!Has(k)) return;
    if (!j_[k].is_boolean()) throw calib::InputError(Where(k) + " must be true or false");
    v = j_[k].get<bool>();
  }
  void Get(const char* k, std::string& v) const {
    if (!Has(k)) return;
    if (!j_[k].is_string()) throw calib::InputError(Where(k) + " must be a string");
    v = j_[k].get<std::string>();
  }
  void Get(const char* k, Eigen::Vector3d& v) const {
    if (!Has(k)) return;
    const json& a = j_[k];
    if (!a.is_array() || a.size() != 3 || !a[0].is_number() || !a[1].is_number() || !a[2].is_number())
      throw calib::InputError(Where(k) + " must be an array of 3 numbers");
    v = {a[0].get<double>(), a[1].get<double>(), a[2].get<double>()};
  }
  void GetPose(const char* k, Eigen::Isometry3d& T) const {
    if (!Has(k)) return;
    Obj p(j_[k], Where(k));
    p.Known({"R", "t"});
    const json& R = p.At("R");
    const json& t = p.At("t");
    if (!R.is_array() || R.size() != 9 || !t.is_array() || t.size() != 3)
      throw calib::InputError(Where(k) + " must be {\"R\": [9 numbers, row-major], \"t\": [3 numbers, metres]}");
    T = Eigen::Isometry3d::Identity();
    for (int i = 0; i < 9; ++i) T.linear()(i / 3, i % 3) = R[i].get<double>();
    for (int i = 0; i < 3; ++i) T.translation()[i] = t[i].get<double>();
  }

 private:
  const json& j_;
  std::string where_;
};

json V3(const Eigen::Vector3d& v) { return json::array({v.x(), v.y(), v.z()}); }
json Pose(const Eigen::Isometry3d& T) {
  json R = json::array(), t = json::array();
  for (int i = 0; i < 9; ++i) R.push_back(T.linear()(i / 3, i % 3));
  for (int i = 0; i < 3; ++i) t.push_back(T.translation()[i]);
  return {{"R", R}, {"t", t}};
}

}  // namespace

Eigen::Isometry3d CameraPlacement::WorldFromCamera() const {
  const Eigen::Vector3d target(0, 0, look_at_height_m);
  const Eigen::Vector3d centre = target + distance_m * Dir(azimuth_deg, elevation_deg);
  const Eigen::Vector3d z = (target - centre).normalized();              // optical axis
  Eigen::Vector3d x = z.cross(Eigen::Vector3d::UnitZ());                 // right (world up x forward... )
  if (x.norm() < 1e-9) x = Eigen::Vector3d::UnitX();                      // looking straight down/up
  x.normalize();
  const Eigen::Vector3d y = z.cross(x);                                  // down in the image
  Eigen::Matrix3d R;
  R.col(0) = x;
  R.col(1) = y;
  R.col(2) = z;
  R = R * Eigen::AngleAxisd(roll_deg * kDeg, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = R;
  T.translation() = centre;
  return T;
}

Eigen::Vector3d LightOptions::DirectionWorld() const { return Dir(azimuth_deg, elevation_deg).normalized(); }

calib::CameraIntrinsics RigConfig::DefaultWebcam() {
  calib::CameraIntrinsics c;
  c.width_px = 640;
  c.height_px = 480;
  c.fx_px = 565.0;
  c.fy_px = 565.0;
  c.cx_px = 322.8;
  c.cy_px = 236.9;
  c.k1 = -0.085;
  c.k2 = 0.12;
  c.p1 = 0.0006;
  c.p2 = -0.0004;
  c.k3 = 0.0;
  return c;
}

Eigen::Isometry3d RigConfig::TableFromCamera(double turntable_deg) const {
  Eigen::Isometry3d table_from_world = Eigen::Isometry3d::Identity();
  table_from_world.linear() = Eigen::AngleAxisd(-turntable_deg * kDeg, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  return table_from_world * WorldFromCamera();
}

void RigConfig::Check() const {
  camera.Check();
  // The distortion must stay monotonic over the image, or Unproject is ambiguous.
  {
    const double rx = std::max(camera.cx_px + 0.5, camera.width_px - 0.5 - camera.cx_px) / camera.fx_px;
    const double ry = std::max(camera.cy_px + 0.5, camera.height_px - 0.5 - camera.cy_px) / camera.fy_px;
    const double rmax = std::hypot(rx, ry) * 1.05;
    double prev = 0;
    for (int i = 1; i <= 200; ++i) {
      const double r = rmax * i / 200;
      const double d = camera.Distort({r, 0}).x();
      if (!(d > prev)) Bad("camera", "distortion folds over within the image (r = " + std::to_string(r) + "); lower |k1|, |k2|, |k3|");
      prev = d;
    }
  }
  Range("placement.distance_m", placement.distance_m, 0.1, 20);
  Range("placement.elevation_deg", placement.elevation_deg, -89, 89);
  Range("placement.azimuth_deg", placement.azimuth_deg, -360, 360);
  Range("placement.look_at_height_m", placement.look_at_height_m, -5, 5);
  Range("placement.roll_deg", placement.roll_deg, -180, 180);
  Range("light.azimuth_deg", light.azimuth_deg, -360, 360);
  Range("light.elevation_deg", light.elevation_deg, -90, 90);
  Range("light.intensity", light.intensity, 0, 10);
  Range("light.ambient", light.ambient, 0, 10);
  Range("sensor.exposure", sensor.exposure, 0, 100);
  Range("sensor.full_well_e", sensor.full_well_e, 10, 1e7);
  Range("sensor.read_noise_e", sensor.read_noise_e, 0, 1e5);
  Range("sensor.blur_sigma_px", sensor.blur_sigma_px, 0, 20);
  if (sensor.response != "srgb" && sensor.response != "linear") Bad("sensor.response", "must be \"srgb\" or \"linear\"");
  Range("plate.radius_m", plate.radius_m, 0.05, 5);
  Range("plate.thickness_m", plate.thickness_m, 0.0, 0.5);
  Color("plate.color", plate.color);
  Range("plate.base_radius_m", plate.base_radius_m, 0.0, plate.radius_m);
  Range("plate.base_height_m", plate.base_height_m, 0.0, 5);
  Color("background.floor_color", background.floor_color);
  Color("background.backdrop_color", background.backdrop_color);
  Range("background.backdrop_distance_m", background.backdrop_distance_m, plate.radius_m, 100);
  Range("quality.samples", quality.samples, 1, 16);
  Range("quality.threads", quality.threads, 0, 256);
  boards.Check();
  if (object.mesh.empty()) Bad("object.mesh", "must be \"teapot\" or a mesh file");
  Range("object.scale", object.scale, 1e-6, 1e6);
  object.teapot.Check();
  static const std::set<std::string> materials = {"auto", "ceramic", "vertex", "texture", "uniform", "smooth", "patches"};
  if (!materials.count(object.material))
    Bad("object.material", "must be auto, ceramic, vertex, texture, uniform, smooth or patches");
  Color("object.color", object.color);
  Range("object.specular", object.specular, 0, 1);
  Range("object.shininess", object.shininess, 1, 10000);
  const Eigen::Matrix3d R = object.table_from_object.linear();
  if (!(R.transpose() * R).isApprox(Eigen::Matrix3d::Identity(), 1e-6) || R.determinant() < 0)
    Bad("object.table_from_object", "R must be a rotation");
  Range("views", views, 1, 100000);
  Range("step_deg", step_deg, -360, 360);
}

RigConfig RigFromJsonText(const std::string& text, const std::string& source, const std::filesystem::path& base_dir) {
  json j;
  try {
    j = json::parse(text);
  } catch (const json::exception& e) {  // syntax, or a number out of range (1e999)
    throw calib::InputError(source + ": not valid JSON: " + e.what());
  }
  RigConfig r;
  Obj top(j, source);
  top.Known({"format", "version", "camera", "placement", "light", "sensor", "plate", "background", "quality", "boards",
             "object", "views", "step_deg", "seed"});
  if (top.Has("format") && top.At("format") != "ngarig-sim-rig") throw calib::InputError(source + ": format must be \"ngarig-sim-rig\"");
  if (top.Has("camera")) {
    Obj c(top.At("camera"), top.Where("camera"));
    c.Known({"width_px", "height_px", "fx_px", "fy_px", "cx_px", "cy_px", "k1", "k2", "p1", "p2", "k3"});
    c.Get("width_px", r.camera.width_px);
    c.Get("height_px", r.camera.height_px);
    // a different image size without an explicit principal point: centre it
    if ((c.Has("width_px") || c.Has("height_px")) && !c.Has("cx_px") && !c.Has("cy_px")) {
      const auto d = RigConfig::DefaultWebcam();
      const double s = r.camera.width_px / 640.0;
      r.camera.cx_px = (d.cx_px + 0.5) * s - 0.5;
      r.camera.cy_px = (d.cy_px + 0.5) * r.camera.height_px / 480.0 - 0.5;
      if (!c.Has("fx_px")) r.camera.fx_px = d.fx_px * s;
      if (!c.Has("fy_px")) r.camera.fy_px = d.fy_px * s;
    }
    c.Get("fx_px", r.camera.fx_px);
    c.Get("fy_px", r.camera.fy_px);
    c.Get("cx_px", r.camera.cx_px);
    c.Get("cy_px", r.camera.cy_px);
    c.Get("k1", r.camera.k1);
    c.Get("k2", r.camera.k2);
    c.Get("p1", r.camera.p1);
    c.Get("p2", r.camera.p2);
    c.Get("k3", r.camera.k3);
  }
  if (top.Has("placement")) {
    Obj p(top.At("placement"), top.Where("placement"));
    p.Known({"distance_m", "elevation_deg", "azimuth_deg", "look_at_height_m", "roll_deg"});
    p.Get("distance_m", r.placement.distance_m);
    p.Get("elevation_deg", r.placement.elevation_deg);
    p.Get("azimuth_deg", r.placement.azimuth_deg);
    p.Get("look_at_height_m", r.placement.look_at_height_m);
    p.Get("roll_deg", r.placement.roll_deg);
  }
  if (top.Has("light")) {
    Obj l(top.At("light"), top.Where("light"));
    l.Known({"azimuth_deg", "elevation_deg", "intensity", "ambient", "shadows"});
    l.Get("azimuth_deg", r.light.azimuth_deg);
    l.Get("elevation_deg", r.light.elevation_deg);
    l.Get("intensity", r.light.intensity);
    l.Get("ambient", r.light.ambient);
    l.Get("shadows", r.light.shadows);
  }
  if (top.Has("sensor")) {
    Obj s(top.At("sensor"), top.Where("sensor"));
    s.Known({"exposure", "full_well_e", "read_noise_e", "noise", "blur_sigma_px", "response"});
    s.Get("response", r.sensor.response);
    s.Get("exposure", r.sensor.exposure);
    s.Get("full_well_e", r.sensor.full_well_e);
    s.Get("read_noise_e", r.sensor.read_noise_e);
    s.Get("noise", r.sensor.noise);
    s.Get("blur_sigma_px", r.sensor.blur_sigma_px);
  }
  if (top.Has("plate")) {
    Obj p(top.At("plate"), top.Where("plate"));
    p.Known({"radius_m", "thickness_m", "color", "base_radius_m", "base_height_m"});
    p.Get("radius_m", r.plate.radius_m);
    p.Get("thickness_m", r.plate.thickness_m);
    p.Get("color", r.plate.color);
    p.Get("base_radius_m", r.plate.base_radius_m);
    p.Get("base_height_m", r.plate.base_height_m);
  }
  if (top.Has("background")) {
    Obj b(top.At("background"), top.Where("background"));
    b.Known({"floor_color", "backdrop_color", "backdrop_distance_m"});
    b.Get("floor_color", r.background.floor_color);
    b.Get("backdrop_color", r.background.backdrop_color);
    b.Get("backdrop_distance_m", r.background.backdrop_distance_m);
  }
  if (top.Has("quality")) {
    Obj q(top.At("quality"), top.Where("quality"));
    q.Known({"samples", "adaptive", "threads"});
    q.Get("samples", r.quality.samples);
    q.Get("adaptive", r.quality.adaptive);
    q.Get("threads", r.quality.threads);
  }
  if (top.Has("boards")) {
    const json& b = top.At("boards");
    if (b.is_string()) {
      std::filesystem::path p = b.get<std::string>();
      if (p != "default" && p.is_relative() && !base_dir.empty()) p = base_dir / p;
      r.boards = calib::LoadBoardLayout(p);
    } else {
      r.boards = calib::BoardLayoutFromJsonText(b.dump(), top.Where("boards"));
    }
  }
  if (top.Has("object")) {
    Obj o(top.At("object"), top.Where("object"));
    o.Known({"mesh", "scale", "teapot", "material", "color", "specular", "shininess", "table_from_object"});
    o.Get("mesh", r.object.mesh);
    if (r.object.mesh != "teapot" && std::filesystem::path(r.object.mesh).is_relative() && !base_dir.empty())
      r.object.mesh = (base_dir / r.object.mesh).string();
    o.Get("scale", r.object.scale);
    o.Get("material", r.object.material);
    o.Get("color", r.object.color);
    o.Get("specular", r.object.specular);
    o.Get("shininess", r.object.shininess);
    o.GetPose("table_from_object", r.object.table_from_object);
    if (o.Has("teapot")) {
      Obj t(o.At("teapot"), o.Where("teapot"));
      t.Known({"body_radius_m", "around", "profile", "tube_around", "handle_along", "spout_along", "flat_base"});
      t.Get("body_radius_m", r.object.teapot.body_radius_m);
      t.Get("around", r.object.teapot.around);
      t.Get("profile", r.object.teapot.profile);
      t.Get("tube_around", r.object.teapot.tube_around);
      t.Get("handle_along", r.object.teapot.handle_along);
      t.Get("spout_along", r.object.teapot.spout_along);
      t.Get("flat_base", r.object.teapot.flat_base);
    }
  }
  top.Get("views", r.views);
  top.Get("step_deg", r.step_deg);
  top.Get("seed", r.seed);
  try {
    r.Check();
  } catch (const std::invalid_argument& e) {
    throw calib::InputError(source + ": " + e.what());
  }
  return r;
}

RigConfig LoadRig(const std::filesystem::path& path) {
  if (path == "default") return RigConfig{};
  return RigFromJsonText(calib::ConfigFileToJsonText(path), path.string(), path.parent_path());
}

std::string RigToJsonText(const RigConfig& r) {
  json j;
  j["format"] = "ngarig-sim-rig";
  j["version"] = 1;
  const auto& c = r.camera;
  j["camera"] = {{"width_px", c.width_px}, {"height_px", c.height_px}, {"fx_px", c.fx_px}, {"fy_px", c.fy_px},
                 {"cx_px", c.cx_px},       {"cy_px", c.cy_px},         {"k1", c.k1},       {"k2", c.k2},
                 {"p1", c.p1},             {"p2", c.p2},               {"k3", c.k3}};
  const auto& p = r.placement;
  j["placement"] = {{"distance_m", p.distance_m}, {"elevation_deg", p.elevation_deg}, {"azimuth_deg", p.azimuth_deg},
                    {"look_at_height_m", p.look_at_height_m}, {"roll_deg", p.roll_deg}};
  const auto& l = r.light;
  j["light"] = {{"azimuth_deg", l.azimuth_deg}, {"elevation_deg", l.elevation_deg}, {"intensity", l.intensity},
                {"ambient", l.ambient}, {"shadows", l.shadows}};
  const auto& s = r.sensor;
  j["sensor"] = {{"exposure", s.exposure}, {"full_well_e", s.full_well_e}, {"read_noise_e", s.read_noise_e},
                 {"noise", s.noise}, {"blur_sigma_px", s.blur_sigma_px}, {"response", s.response}};
  const auto& pl = r.plate;
  j["plate"] = {{"radius_m", pl.radius_m}, {"thickness_m", pl.thickness_m}, {"color", V3(pl.color)},
                {"base_radius_m", pl.base_radius_m}, {"base_height_m", pl.base_height_m}};
  const auto& b = r.background;
  j["background"] = {{"floor_color", V3(b.floor_color)}, {"backdrop_color", V3(b.backdrop_color)},
                     {"backdrop_distance_m", b.backdrop_distance_m}};
  j["quality"] = {{"samples", r.quality.samples}, {"adaptive", r.quality.adaptive}, {"threads", r.quality.threads}};
  j["boards"] = json::parse(calib::BoardLayoutToJsonText(r.boards));
  const auto& o = r.object;
  const auto& t = o.teapot;
  j["object"] = {{"mesh", o.mesh},
                 {"scale", o.scale},
                 {"material", o.material},
                 {"color", V3(o.color)},
                 {"specular", o.specular},
                 {"shininess", o.shininess},
                 {"table_from_object", Pose(o.table_from_object)},
                 {"teapot",
                  {{"body_radius_m", t.body_radius_m}, {"around", t.around}, {"profile", t.profile},
                   {"tube_around", t.tube_around}, {"handle_along", t.handle_along}, {"spout_along", t.spout_along},
                   {"flat_base", t.flat_base}}}};
  j["views"] = r.views;
  j["step_deg"] = r.step_deg;
  j["seed"] = r.seed;
  return j.dump(2) + "\n";
}

}  // namespace ngarig::sim
