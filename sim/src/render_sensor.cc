// Renderer: frames, the sensor model, ground truth.
#include <array>
#include <cmath>
#include <numbers>
#include <opencv2/imgproc.hpp>

#include "render_impl.h"
#include "render_trace.h"

namespace ngarig::sim {

struct Renderer::Cache {
  explicit Cache(const calib::CameraIntrinsics& c) : table(c) {}
  UndistortTable table;
};

Renderer::Renderer(std::shared_ptr<const Scene> scene)
    : scene_(std::move(scene)), cache_(std::make_unique<Cache>(scene_->rig().camera)) {}
Renderer::~Renderer() = default;

LinearFrame Renderer::RenderLinear(double turntable_deg) const {
  LinearFrame f;
  RenderLinear(turntable_deg, f);
  return f;
}

void Renderer::RenderLinear(double turntable_deg, LinearFrame& f) const {
  const SceneImpl& s = scene_->impl();
  RenderImage(s, MakeView(s, turntable_deg, true), cache_->table, f.radiance, f.coverage);
}

LinearFrame Renderer::RenderBackground(double turntable_deg) const {
  LinearFrame f;
  const SceneImpl& s = scene_->impl();
  RenderImage(s, MakeView(s, turntable_deg, false), cache_->table, f.radiance, f.coverage);
  return f;
}

namespace {

inline uint64_t Mix64(uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

// A standard normal variate from a counter: the sum of four uniforms (Irwin-Hall), scaled to unit
// variance. Exact mean and variance, tails cut at +-3.46 sigma; fast and identical on every platform.
inline float Normal(uint64_t seed, uint64_t counter) {
  const uint64_t r = Mix64(seed ^ Mix64(counter));
  const float s = static_cast<float>((r & 0xffff) + ((r >> 16) & 0xffff) + ((r >> 32) & 0xffff) + (r >> 48)) / 65536.0f;
  return (s - 2.0f) * 1.7320508f;
}

using Lut = std::array<uint8_t, 65536>;
Lut MakeLut(bool srgb) {
  Lut t{};
  for (int i = 0; i < 65536; ++i) {
    const double v = i / 65535.0;
    const double e = !srgb ? v : v <= 0.0031308 ? 12.92 * v : 1.055 * std::pow(v, 1 / 2.4) - 0.055;
    t[i] = static_cast<uint8_t>(std::lround(std::clamp(e, 0.0, 1.0) * 255.0));
  }
  return t;
}
const Lut& ResponseLut(const std::string& response) {
  static const Lut srgb = MakeLut(true), linear = MakeLut(false);
  return response == "linear" ? linear : srgb;
}

}  // namespace

cv::Mat Renderer::Expose(const cv::Mat& radiance, uint64_t seed) const {
  const SensorOptions& so = scene_->rig().sensor;
  CV_Assert(radiance.type() == CV_32FC3);
  cv::Mat L = radiance;
  if (so.blur_sigma_px > 0) cv::GaussianBlur(radiance, L, cv::Size(0, 0), so.blur_sigma_px, so.blur_sigma_px, cv::BORDER_REFLECT);
  cv::Mat out(L.rows, L.cols, CV_8UC3);
  const auto& lut = ResponseLut(so.response);
  const float fw = static_cast<float>(so.full_well_e), read2 = static_cast<float>(so.read_noise_e * so.read_noise_e);
  const float gain = static_cast<float>(so.exposure);
  const uint64_t sk = Mix64(seed * 0x2545F4914F6CDD1Dull + 0x1234567ull);
  for (int y = 0; y < L.rows; ++y) {
    const float* in = L.ptr<float>(y);
    uint8_t* o = out.ptr<uint8_t>(y);
    for (int x = 0; x < L.cols * 3; ++x) {
      float v = std::max(0.0f, in[x] * gain);
      if (so.noise) {
        float e = v * fw;
        e += std::sqrt(e + read2) * Normal(sk, static_cast<uint64_t>(y) * L.cols * 3 + x);
        v = e / fw;
      }
      v = std::clamp(v, 0.0f, 1.0f);
      o[x] = lut[static_cast<std::size_t>(v * 65535.0f + 0.5f)];
    }
  }
  return out;
}

cv::Mat Renderer::Render(double turntable_deg, uint64_t seed) const { return Expose(RenderLinear(turntable_deg).radiance, seed); }

cv::Mat Renderer::Mask(const cv::Mat& coverage) {
  cv::Mat m(coverage.rows, coverage.cols, CV_8UC1);
  for (int y = 0; y < coverage.rows; ++y) {
    const float* c = coverage.ptr<float>(y);
    uint8_t* o = m.ptr<uint8_t>(y);
    for (int x = 0; x < coverage.cols; ++x) o[x] = c[x] >= 0.5f ? 255 : 0;
  }
  return m;
}

ViewTruth Renderer::Truth(double turntable_deg) const {
  const SceneImpl& s = scene_->impl();
  const RigConfig& rig = s.rig;
  const ViewGeom v = MakeView(s, turntable_deg, true);
  ViewTruth vt;
  vt.turntable_deg = turntable_deg;
  vt.table_from_camera = rig.TableFromCamera(turntable_deg);
  const Eigen::Isometry3d camera_from_table = vt.table_from_camera.inverse();
  const calib::CameraIntrinsics& K = rig.camera;
  const calib::TagFamilyInfo& fam = rig.boards.Family();
  // Is table point p seen directly on board b (nothing in front of it)?
  auto seen_on_board = [&](const Eigen::Vector3d& p_t, int b) {
    const Eigen::Vector3d p_w = v.R_tw.transpose() * p_t;
    const Eigen::Vector3d d_w = p_w - v.c_w;
    const SurfaceHit h = Trace(s, v, Ray{v.c_w, d_w, v.c_t, v.R_tw * d_w}, 1e-9, 1.0 + 1e-6, true);
    return h.kind == HitKind::kBoard && h.index == b && h.t >= 1.0 - 1e-6;
  };
  for (const calib::LayoutTag& lt : rig.boards.AllTags()) {
    TagTruth t;
    t.id = lt.id;
    t.board = lt.board;
    t.corners_table = lt.corners_table;
    const BoardPrim& bp = s.boards[lt.board];
    auto to_table = [&](const Eigen::Vector2d& q) { return Eigen::Vector3d(bp.R_tb * Eigen::Vector3d(q.x(), q.y(), 0) + bp.t_tb); };
    Eigen::Vector3d centre = Eigen::Vector3d::Zero();
    for (const auto& c : lt.corners_table) centre += c / 4;
    const Eigen::Vector3d to_cam = v.c_t - centre;
    t.facing = lt.normal_table.dot(to_cam) > 0;
    t.view_angle_deg = std::acos(std::clamp(lt.normal_table.dot(to_cam.normalized()), -1.0, 1.0)) * 180 / std::numbers::pi;
    bool all_project = true;
    for (int k = 0; k < 4; ++k) {
      const auto p = K.Project(camera_from_table * lt.corners_table[k]);
      if (!p) {
        all_project = false;
        continue;
      }
      t.corners_px[k] = *p;
    }
    // the whole tag image (quiet ring included) on the image
    t.in_image = all_project;
    const double W = lt.tag.total_width;
    for (const auto& uv : {Eigen::Vector2d(0, 0), Eigen::Vector2d(W, 0), Eigen::Vector2d(W, W), Eigen::Vector2d(0, W)}) {
      const auto p = K.Project(camera_from_table * to_table(lt.tag.FromTagImage(uv.x(), uv.y())));
      if (!p || !K.InImage(*p)) t.in_image = false;
    }
    if (all_project) {
      t.min_side_px = 1e300;
      for (int k = 0; k < 4; ++k) t.min_side_px = std::min(t.min_side_px, (t.corners_px[k] - t.corners_px[(k + 1) % 4]).norm());
      t.cell_px = t.min_side_px / fam.width_at_border;
    }
    for (int k = 0; k < 4; ++k) {
      const Eigen::Vector3d inset = lt.corners_table[k] + 1e-3 * (centre - lt.corners_table[k]);
      t.corner_visible[k] = all_project && K.InImage(t.corners_px[k]) && t.facing && seen_on_board(inset, lt.board);
    }
    t.unoccluded = t.facing;
    constexpr int kGrid = 11;
    int shadowed = 0;
    const Eigen::Vector3d n_w = v.R_tw.transpose() * lt.normal_table;
    const bool faces_light = n_w.dot(v.l_w) > 0;
    for (int i = 0; i < kGrid; ++i)
      for (int j = 0; j < kGrid; ++j) {
        const double u = (i + 0.5) * W / kGrid, w = (j + 0.5) * W / kGrid;
        const Eigen::Vector3d p_t = to_table(lt.tag.FromTagImage(u, w));
        if (t.unoccluded && !seen_on_board(p_t, lt.board)) t.unoccluded = false;
        if (!faces_light || !rig.light.shadows) {
          shadowed += faces_light ? 0 : 1;
          continue;
        }
        const Eigen::Vector3d o_t = p_t + lt.normal_table * 2e-5;
        const Eigen::Vector3d o_w = v.R_tw.transpose() * o_t;
        shadowed += Occluded(s, v, Ray{o_w, v.l_w, o_t, v.l_t}, 1e3) ? 1 : 0;
      }
    t.shadowed_fraction = static_cast<double>(shadowed) / (kGrid * kGrid);
    t.fully_visible = t.facing && t.in_image && t.unoccluded;
    t.detectable = t.fully_visible && t.cell_px >= kDetectableCellPx && t.view_angle_deg <= kDetectableViewDeg &&
                   (shadowed == 0 || shadowed == kGrid * kGrid);
    vt.tags.push_back(t);
  }
  return vt;
}

}  // namespace ngarig::sim
