#pragma once
// The simulated rig in one description: the camera (intrinsics and where it stands), the turntable plate
// and its boards, the object, the lights, the backdrop, the sensor and the renderer's quality. Loaded from
// one JSON or YAML file (docs/sim-rig.md lists every field and the documented default).
//
// Frames (docs/conventions.md): `world` is fixed to the room and coincides with the table frame when the
// turntable is at 0 deg. The camera is fixed in the world; the table turns counter-clockwise (seen from
// above) by the turntable angle a: world_from_table(a) = Rz(a), so
// table_from_camera(a) = Rz(-a) * world_from_camera.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <filesystem>
#include <string>

#include "ngarig/calib/board.h"
#include "ngarig/calib/camera.h"
#include "ngarig/sim/teapot.h"

namespace ngarig::sim {

// Where the camera stands, in the world frame, as a look-at: the optical axis passes through the point
// (0, 0, look_at_height_m) on the turntable axis.
struct CameraPlacement {
  double distance_m = 0.72;        // camera centre to the look-at point, 0.1..20 m
  double elevation_deg = 38.0;     // above the plate's plane, -89..89 deg
  double azimuth_deg = -90.0;      // around the axis from world +x, counter-clockwise seen from above
                                   // (-90: the camera looks along +y; the spout, at +x, is on the right)
  double look_at_height_m = 0.06;  // metres above the plate's top surface
  double roll_deg = 0.0;           // about the optical axis, clockwise in the image

  Eigen::Isometry3d WorldFromCamera() const;
};

// One directional light (the sun-like key light) plus ambient light. Radiance units are relative: a
// white Lambertian surface facing the light unshadowed reflects ambient + intensity.
struct LightOptions {
  double azimuth_deg = -55.0;  // direction TOWARDS the light, world frame, as CameraPlacement
  double elevation_deg = 62.0;
  double intensity = 0.80;     // directional part, 0..10
  double ambient = 0.22;       // ambient part, 0..10
  bool shadows = true;         // cast shadows (object, boards, plate) from the directional light

  Eigen::Vector3d DirectionWorld() const;  // unit, towards the light
};

// The camera's sensor and its processing, applied to the rendered linear radiance.
struct SensorOptions {
  double exposure = 1.0;         // scale on the radiance before the response, 0..100
  double full_well_e = 5000;     // electrons at white (1.0 after exposure): shot noise sigma = sqrt(e)
  double read_noise_e = 8;       // read noise, electrons rms
  bool noise = true;             // false: noise-free (blur and quantisation still apply)
  double blur_sigma_px = 0.0;    // Gaussian optical blur, pixels (0 = none), 0..20
  // The camera's response curve to 8-bit BGR: "srgb" (default: what a UVC webcam delivers) or "linear"
  // (a machine-vision camera, gamma 1). Note for corner detection: the sRGB curve brightens
  // partly-covered edge pixels, so a detector run on the 8-bit sRGB image sees dark squares about
  // 0.2 px smaller than they are (docs/sim-rig.md); linearise first, or render "linear".
  std::string response = "srgb";
};

// The turntable: a disc turning with the table frame, on a fixed base standing on the floor.
struct PlateOptions {
  double radius_m = 0.40;        // plate radius
  double thickness_m = 0.018;    // plate thickness (its side is visible)
  Eigen::Vector3d color{0.055, 0.058, 0.065};  // linear RGB albedo (a dark grey anodised plate)
  double base_radius_m = 0.16;   // the fixed base under the plate
  double base_height_m = 0.09;   // from the floor to the plate's underside
};

// The room: a floor (the bench the turntable stands on) and a backdrop behind the turntable.
struct BackgroundOptions {
  Eigen::Vector3d floor_color{0.30, 0.27, 0.23};     // linear RGB, a light grey-brown bench (textured)
  Eigen::Vector3d backdrop_color{0.05, 0.11, 0.24};  // linear RGB, a blue cloth
  double backdrop_distance_m = 0.75;  // from the axis, on the far side from the camera
};

struct RenderQuality {
  int samples = 4;        // per axis in pixels where something changes (edges): samples^2 rays, 1..16
  bool adaptive = true;   // false: every pixel gets samples^2 rays (slow, for checking the adaptive path)
  int threads = 1;        // 1 = single-threaded (deterministic either way), 0 = all cores
};

// The object on the turntable.
struct ObjectOptions {
  std::string mesh = "teapot";   // "teapot" (the built-in closed teapot) or a mesh file (.ply .obj .stl .off)
  double scale = 1.0;            // file units to metres (mesh files only)
  TeapotOptions teapot;          // tessellation of the built-in teapot
  // "ceramic": the procedural glaze (a deterministic 3D colour pattern), "vertex": the mesh's per-vertex
  // colours, "texture": its texture image and uv, "uniform": `color`, "smooth": slowly varying colour
  // (tan, blue, green, dark grey over ~10 cm), "patches": large flat-colour patches (~45 mm cells). "auto": texture if the mesh has
  // one, else vertex colours if it has them, else ceramic.
  std::string material = "auto";
  Eigen::Vector3d color{0.7, 0.7, 0.7};  // linear RGB albedo for "uniform"
  double specular = 0.18;        // mild Blinn-Phong highlight weight, 0..1
  double shininess = 40;         // Blinn-Phong exponent, 1..10000
  // Where the mesh sits on the plate (mesh coordinates -> table frame, metres).
  Eigen::Isometry3d table_from_object = Eigen::Isometry3d::Identity();
};

struct RigConfig {
  // The default: a 640 x 480 webcam (fx = fy = 565 px, about 59 deg horizontal field of view) with mild
  // barrel distortion and a principal point off centre, as a real one.
  calib::CameraIntrinsics camera = DefaultWebcam();
  CameraPlacement placement;
  LightOptions light;
  SensorOptions sensor;
  PlateOptions plate;
  BackgroundOptions background;
  RenderQuality quality;
  calib::BoardLayout boards = calib::DefaultRigLayout();
  ObjectOptions object;
  int views = 20;                // views per sweep
  double step_deg = 18.0;        // view k is taken at k * step_deg
  uint64_t seed = 1;             // sensor noise seed (a run's views use seed, seed + 1, ...)

  static calib::CameraIntrinsics DefaultWebcam();
  // Throws std::invalid_argument (calib::InputError) naming the field and the accepted range.
  void Check() const;
  Eigen::Isometry3d WorldFromCamera() const { return placement.WorldFromCamera(); }
  Eigen::Isometry3d TableFromCamera(double turntable_deg) const;
};

// Rig files: JSON (.json) or YAML (.yaml/.yml). Every field is optional (the default above); unknown
// fields are errors. "boards" is either a layout object (docs/boards.md) or a path to a layout file
// (relative to the rig file). "default" as a path gives RigConfig{}.
RigConfig LoadRig(const std::filesystem::path& path);
RigConfig RigFromJsonText(const std::string& text, const std::string& source = "<rig>",
                          const std::filesystem::path& base_dir = {});
std::string RigToJsonText(const RigConfig& rig);

}  // namespace ngarig::sim
