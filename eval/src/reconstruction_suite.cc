// The reconstruction suite (reconstruction_suite.h).
#include "ngarig/eval/reconstruction_suite.h"

#include "ngarig/planner/nga.h"

#include <fmt/format.h>
#include <sys/resource.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <numbers>
#include <atomic>
#include <chrono>
#include <cmath>
#include <fstream>
#include <limits>
#include <memory>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "ngarig/planner/mesh_io.h"
#include "ngarig/planner/mesh_preview.h"
#include "ngarig/planner/middlebury.h"
#include "ngarig/planner/reconstruction_io.h"
#include "ngarig/planner/silhouette.h"
#include "ngarig/sim/render.h"
#include "ngarig/util/atomic_write.h"

namespace ngarig::eval {
namespace {

namespace fs = std::filesystem;
using planner::SilhouetteMethod;

double Since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

template <typename F>
void InArena(int threads, F&& f) {
  if (threads > 0) {
    tbb::task_arena arena(threads);
    arena.execute(f);
  } else {
    f();
  }
}

// The truth's depth along each pinhole pixel ray (camera z, metres; +inf where the truth is not), over
// the image of the same K (pixel centres at integer coordinates, OpenCV's convention).
std::vector<float> DepthMap(const planner::TriangleMesh& mesh, const calib::CameraIntrinsics& cam,
                            const Eigen::Isometry3d& camera_from_table, int w, int h) {
  std::vector<float> depth(static_cast<std::size_t>(w) * static_cast<std::size_t>(h),
                           std::numeric_limits<float>::infinity());
  std::vector<Eigen::Vector3d> p(mesh.vertices.size());
  for (std::size_t i = 0; i < p.size(); ++i) p[i] = camera_from_table * mesh.vertices[i];
  for (const auto& f : mesh.faces) {
    const Eigen::Vector3d& a = p[static_cast<std::size_t>(f[0])];
    const Eigen::Vector3d& b = p[static_cast<std::size_t>(f[1])];
    const Eigen::Vector3d& c = p[static_cast<std::size_t>(f[2])];
    if (a.z() < 1e-3 || b.z() < 1e-3 || c.z() < 1e-3) continue;
    const Eigen::Vector2d A(cam.fx_px * a.x() / a.z() + cam.cx_px, cam.fy_px * a.y() / a.z() + cam.cy_px);
    const Eigen::Vector2d B(cam.fx_px * b.x() / b.z() + cam.cx_px, cam.fy_px * b.y() / b.z() + cam.cy_px);
    const Eigen::Vector2d C(cam.fx_px * c.x() / c.z() + cam.cx_px, cam.fy_px * c.y() / c.z() + cam.cy_px);
    const double area = (B - A).x() * (C - A).y() - (B - A).y() * (C - A).x();
    if (std::abs(area) < 1e-12) continue;
    const int x0 = std::max(0, static_cast<int>(std::ceil(std::min({A.x(), B.x(), C.x()}))));
    const int x1 = std::min(w - 1, static_cast<int>(std::floor(std::max({A.x(), B.x(), C.x()}))));
    const int y0 = std::max(0, static_cast<int>(std::ceil(std::min({A.y(), B.y(), C.y()}))));
    const int y1 = std::min(h - 1, static_cast<int>(std::floor(std::max({A.y(), B.y(), C.y()}))));
    const double ia = 1 / a.z(), ib = 1 / b.z(), ic = 1 / c.z();
    for (int y = y0; y <= y1; ++y)
      for (int x = x0; x <= x1; ++x) {
        const Eigen::Vector2d q(x, y);
        const double wa = ((B - q).x() * (C - q).y() - (B - q).y() * (C - q).x()) / area;
        const double wb = ((C - q).x() * (A - q).y() - (C - q).y() * (A - q).x()) / area;
        const double wc = 1 - wa - wb;
        if (wa < 0 || wb < 0 || wc < 0) continue;
        const float z = static_cast<float>(1 / (wa * ia + wb * ib + wc * ic));  // perspective-correct
        float& d = depth[static_cast<std::size_t>(y) * static_cast<std::size_t>(w) + static_cast<std::size_t>(x)];
        d = std::min(d, z);
      }
  }
  return depth;
}


}  // namespace

BackgroundPass::BackgroundPass(const sim::RigConfig& rig_in) {
  sim::RigConfig rig = rig_in;
  auto scene = std::make_shared<const sim::Scene>(rig, planner::TriangleMesh{});
  const sim::Renderer r(scene);
  frames_.resize(static_cast<std::size_t>(rig.views));
  for (int k = 0; k < rig.views; ++k)
    frames_[static_cast<std::size_t>(k)] =
        r.Expose(r.RenderBackground(k * rig.step_deg).radiance, rig.seed + 100000u + static_cast<uint64_t>(k));
}

RenderedCase RenderCase(const std::string& object, const std::string& material, const SuiteOptions& o,
                        const BackgroundPass& background) {
  const auto t0 = std::chrono::steady_clock::now();
  RenderedCase rc;
  rc.object = sim::MakeSuiteObject(object, o.ycb_dir, o.truth_mesh_step_m);
  rc.material = material;
  if (!sim::MaterialApplies(material, rc.object))
    throw std::invalid_argument("material '" + material + "' does not apply to object '" + object + "'");
  sim::RigConfig rig = o.rig;
  sim::ApplyMaterial(material, rig.object);
  rig.quality.threads = o.threads;
  if (static_cast<int>(background.frames().size()) != rig.views)
    throw std::invalid_argument("the background pass has " + std::to_string(background.frames().size()) +
                                " frames for a rig of " + std::to_string(rig.views) + " views");
  auto scene = std::make_shared<const sim::Scene>(rig, rc.object.mesh);
  const sim::Renderer r(scene);
  for (int k = 0; k < rig.views; ++k) {
    const double deg = k * rig.step_deg;
    const sim::LinearFrame f = r.RenderLinear(deg);
    planner::CalibratedView v;
    v.name = fmt::format("view_{:03d}", k);
    v.camera = rig.camera;
    v.table_from_camera = rig.TableFromCamera(deg);
    v.image = r.Expose(f.radiance, rig.seed + static_cast<uint64_t>(k));
    v.background = background.frames()[static_cast<std::size_t>(k)];
    rc.true_masks.push_back(sim::Renderer::Mask(f.coverage));
    rc.views.push_back(std::move(v));
  }
  rc.render_s = Since(t0);
  return rc;
}

double VisibleTruthVolume(const planner::TriangleMesh& truth, const std::vector<planner::ObservingCamera>& cameras,
                          int min_views, double step) {
  const Eigen::AlignedBox3d b = planner::BoundingBox(truth);
  const Eigen::Vector3d first(b.min().x() + 0.5 * step, b.min().y() + 0.5 * step, std::max(0.0, b.min().z()) + 0.5 * step);
  const Eigen::Vector3i n = ((b.max() - first) / step).array().floor().cast<int>().max(0).matrix() + Eigen::Vector3i::Ones();
  const std::vector<uint8_t> inside = planner::VoxeliseMesh(truth, first, step, n);
  struct Cam {
    Eigen::Isometry3d camera_from_table;
    const calib::CameraIntrinsics* K;
    std::vector<float> depth;
  };
  std::vector<Cam> cams(cameras.size());
  tbb::parallel_for(std::size_t{0}, cameras.size(), [&](std::size_t i) {
    cams[i].camera_from_table = cameras[i].table_from_camera.inverse();
    cams[i].K = &cameras[i].camera;
    cams[i].depth = DepthMap(truth, cameras[i].camera, cams[i].camera_from_table, cameras[i].camera.width_px,
                             cameras[i].camera.height_px);
  });
  std::atomic<long long> kept{0};
  tbb::parallel_for(0, n.z(), [&](int z) {
    long long local = 0;
    for (int y = 0; y < n.y(); ++y)
      for (int x = 0; x < n.x(); ++x) {
        const std::size_t i = static_cast<std::size_t>(x) + static_cast<std::size_t>(n.x()) *
                                                               (static_cast<std::size_t>(y) + static_cast<std::size_t>(n.y()) * z);
        if (inside[i]) {
          ++local;
          continue;
        }
        const Eigen::Vector3d p = first + step * Eigen::Vector3d(x, y, z);
        int seen = 0;
        for (const Cam& c : cams) {
          const Eigen::Vector3d q = c.camera_from_table * p;
          if (q.z() < 1e-3) continue;
          const auto px = c.K->Project(q);  // distortion included: is it in the image?
          if (!px || px->x() < -0.5 || px->y() < -0.5 || px->x() > c.K->width_px - 0.5 || px->y() > c.K->height_px - 0.5)
            continue;
          const int u = static_cast<int>(std::lround(c.K->fx_px * q.x() / q.z() + c.K->cx_px));
          const int v = static_cast<int>(std::lround(c.K->fy_px * q.y() / q.z() + c.K->cy_px));
          if (u < 0 || v < 0 || u >= c.K->width_px || v >= c.K->height_px) continue;
          const float d = c.depth[static_cast<std::size_t>(v) * static_cast<std::size_t>(c.K->width_px) +
                                  static_cast<std::size_t>(u)];
          if (q.z() < d - 0.5 * step) ++seen;  // in front of the truth: this view sees it empty
          if (seen >= min_views) break;
        }
        if (seen < min_views) ++local;
      }
    kept += local;
  });
  return static_cast<double>(kept.load()) * step * step * step;
}

void WriteCaseInputs(const RenderedCase& rc, const fs::path& dir) {
  for (const char* sub : {"views", "background", "masks"}) fs::create_directories(dir / sub);
  auto write_png = [](const fs::path& file, const cv::Mat& image) {
    if (!image.empty() && !cv::imwrite(file.string(), image)) throw std::runtime_error(file.string() + ": cannot write");
  };
  nlohmann::json cams = nlohmann::json::array();
  for (std::size_t i = 0; i < rc.views.size(); ++i) {
    const auto& v = rc.views[i];
    write_png(dir / "views" / (v.name + ".png"), v.image);
    write_png(dir / "background" / (v.name + ".png"), v.background);
    write_png(dir / "masks" / (v.name + ".png"), rc.true_masks[i]);
    const auto& c = v.camera;
    const Eigen::Matrix4d T = v.table_from_camera.matrix();
    nlohmann::json t = nlohmann::json::array();
    for (int r = 0; r < 4; ++r)
      for (int k = 0; k < 4; ++k) t.push_back(T(r, k));
    cams.push_back({{"name", v.name}, {"fx", c.fx_px}, {"fy", c.fy_px}, {"cx", c.cx_px}, {"cy", c.cy_px},
                    {"dist", {c.k1, c.k2, c.p1, c.p2, c.k3}}, {"w", c.width_px}, {"h", c.height_px},
                    {"table_from_camera", t}});
  }
  const fs::path file = dir / "cameras.json";
  util::WriteFileAtomic(file, cams.dump(1) + "\n");
}

namespace {

double LineAngleDeg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::acos(std::clamp(std::abs(a.normalized().dot(b.normalized())), 0.0, 1.0)) * 180.0 / std::numbers::pi;
}

// Distance of point p from the line q + t u.
double PointLineDistance(const Eigen::Vector3d& p, const Eigen::Vector3d& q, const Eigen::Vector3d& u) {
  const Eigen::Vector3d d = p - q;
  return (d - d.dot(u.normalized()) * u.normalized()).norm();
}

}  // namespace

PanelComparison ComparePanels(const planner::TriangleMesh& scan, const planner::TriangleMesh& truth) {
  PanelComparison c;
  planner::NgaOptions o;
  planner::ApplyNgaProfile(o, planner::NgaProfile::kScan);
  planner::NgaResult s, t;
  try {
    const planner::NgaPlanner planner(o);
    t = planner.Plan(truth);
    s = planner.Plan(scan);
  } catch (const std::exception& e) {
    c.error = e.what();
    return c;
  }
  if (t.axes.empty() || s.axes.empty()) {
    c.error = t.axes.empty() ? "no axis on the true mesh" : "no axis on the reconstruction";
    return c;
  }
  c.measured = true;
  const planner::NgaAxis& ta = t.axes[0];
  const planner::NgaAxis& sa = s.axes[0];
  c.truth_ill_defined = ta.ill_defined;
  c.scan_ill_defined = sa.ill_defined;
  c.top_angle_deg = LineAngleDeg(ta.direction, sa.direction);
  c.top_distance_mm = 1e3 * PointLineDistance(ta.point, sa.point, sa.direction);
  const std::size_t k = 4;
  for (std::size_t i = 0; i < std::min(k, t.axes.size()); ++i) {
    if (t.axes[i].ill_defined) continue;  // its direction is arbitrary within a plane: nothing to match
    ++c.truth_top;
    for (std::size_t j = 0; j < std::min(k, s.axes.size()); ++j)
      if (LineAngleDeg(t.axes[i].direction, s.axes[j].direction) <= 10 &&
          1e3 * PointLineDistance(t.axes[i].point, s.axes[j].point, s.axes[j].direction) <= 10) {
        ++c.matched_top;
        break;
      }
  }
  c.ok = c.truth_ill_defined == c.scan_ill_defined &&
         (c.truth_ill_defined || (c.top_angle_deg <= 5 && c.top_distance_mm <= 3)) && c.matched_top == c.truth_top;
  return c;
}

CaseResult RunCase(const RenderedCase& rc, SilhouetteMethod path, const SuiteOptions& o) {
  CaseResult cr;
  cr.object = rc.object.name;
  cr.material = rc.material;
  cr.path = path;
  const planner::TriangleMesh& truth = rc.object.mesh;
  const planner::MeshTopology tt = planner::AnalyzeTopology(truth);
  cr.truth_genus = rc.object.genus;
  cr.truth_components = std::max(1, tt.components);
  cr.truth_volume_m3 = planner::SignedVolume(truth);
  std::vector<planner::ObservingCamera> cams;
  for (const auto& v : rc.views) cams.push_back({v.camera, v.table_from_camera});
  InArena(o.threads, [&] {
    cr.visible_truth_volume_m3 = VisibleTruthVolume(truth, cams, o.evaluation.observed_min_views, 0.0015);
  });

  std::vector<planner::CalibratedView> views = rc.views;
  if (path == SilhouetteMethod::kColourModel || path == SilhouetteMethod::kPredicted)
    for (auto& v : views) v.background.release();
  planner::ReconstructionOptions ro = o.reconstruction;
  ro.silhouette.method = path;
  ro.threads = o.threads;
  planner::ReconstructionResult r;
  const auto t0 = std::chrono::steady_clock::now();
  try {
    r = planner::Reconstruct(views, ro);
  } catch (const std::exception& e) {
    cr.error = e.what();
    cr.reconstruct_s = Since(t0);
    return cr;
  }
  cr.reconstruct_s = Since(t0);
  cr.self_check = r.self_check;
  double s_sum = 0;
  cr.silhouette_iou_min = 1;
  for (std::size_t i = 0; i < views.size(); ++i) {
    const double iou = planner::MaskIoU(r.masks[i], rc.true_masks[i]);
    s_sum += iou;
    cr.silhouette_iou_min = std::min(cr.silhouette_iou_min, iou);
  }
  cr.silhouette_iou_mean = s_sum / static_cast<double>(views.size());

  auto measure = [&](const planner::TriangleMesh& mesh) {
    MeshFigures f;
    if (mesh.faces.empty()) return f;
    f.measured = true;
    planner::Evaluation e;
    InArena(o.threads, [&] { e = planner::EvaluateAgainstTruth(mesh, truth, cams, o.evaluation); });
    f.accuracy_p90_mm = e.accuracy_p90_m * 1e3;
    f.accuracy_p90_observed_mm = e.observed_accuracy_p90_m * 1e3;
    f.completeness = e.completeness;
    f.completeness_observed = e.observed_completeness;
    const planner::MeshTopology t = planner::AnalyzeTopology(mesh);
    f.components = t.components;
    f.genus = t.genus;
    const double vol = planner::SignedVolume(mesh);
    f.volume_ratio = cr.truth_volume_m3 > 0 ? vol / cr.truth_volume_m3 : 0;
    f.volume_ratio_visible = cr.visible_truth_volume_m3 > 0 ? vol / cr.visible_truth_volume_m3 : 0;
    std::vector<double> own(views.size()), truem(views.size());
    InArena(o.threads, [&] {
      tbb::parallel_for(std::size_t{0}, views.size(), [&](std::size_t i) {
        const cv::Mat m = planner::RenderMask(mesh, views[i].camera, views[i].table_from_camera);
        own[i] = planner::MaskIoU(m, r.masks[i]);
        truem[i] = planner::MaskIoU(m, rc.true_masks[i]);
      });
    });
    auto mean = [](const std::vector<double>& v) {
      double s = 0;
      for (const double x : v) s += x;
      return v.empty() ? 0.0 : s / static_cast<double>(v.size());
    };
    f.reprojection_iou_mean = mean(own);
    f.reprojection_iou_min = own.empty() ? 0 : *std::min_element(own.begin(), own.end());
    f.truth_mask_iou_mean = mean(truem);
    f.truth_mask_iou_min = truem.empty() ? 0 : *std::min_element(truem.begin(), truem.end());
    return f;
  };
  cr.result = measure(r.mesh);
  cr.hull = r.self_check.fell_back ? cr.result : measure(r.hull_mesh.faces.empty() ? r.mesh : r.hull_mesh);

  InArena(o.threads, [&] { cr.panel = ComparePanels(r.mesh, truth); });
  cr.topology_ok = cr.result.components == cr.truth_components && cr.result.genus == cr.truth_genus;
  auto in_range = [](double x) { return x >= 0.9 && x <= 1.15; };
  cr.volume_ok = in_range(cr.result.volume_ratio) || in_range(cr.result.volume_ratio_visible);
  cr.not_worse_than_hull = cr.result.truth_mask_iou_mean >= cr.hull.truth_mask_iou_mean - 0.005 &&
                           cr.result.accuracy_p90_observed_mm <= cr.hull.accuracy_p90_observed_mm + 0.05;

  if (!o.out_dir.empty()) {
    const fs::path dir = o.out_dir / fmt::format("{}-{}-{}", cr.object, cr.material, planner::SilhouetteMethodName(path));
    fs::create_directories(dir / "masks");
    planner::SaveMesh(r.mesh, dir / "mesh.ply");
    planner::SaveMesh(truth, dir / "truth.ply");
    if (!r.hull_mesh.faces.empty()) planner::SaveMesh(r.hull_mesh, dir / "hull.ply");
    std::vector<cv::Mat> overlays;
    for (std::size_t i = 0; i < views.size(); ++i) {
      cv::imwrite((dir / "masks" / (views[i].name + ".png")).string(), r.masks[i]);
      if (i % 5 == 0) overlays.push_back(planner::MaskOverlay(views[i].image, r.masks[i], rc.true_masks[i]));
    }
    cv::imwrite((dir / "masks.png").string(), planner::Montage(overlays, 2, 480));
    WriteCaseInputs(rc, dir / "inputs");
    cv::imwrite((dir / "mesh_views.png").string(), planner::RenderThreeViews(r.mesh, 360, cr.object + " " + cr.material));
    cv::imwrite((dir / "truth_error.png").string(),
                planner::RenderThreeViews(planner::TruthErrorMap(r.mesh, truth, cams, o.evaluation), 360,
                                          "green <= 2 mm, red >= 6 mm, blue unobserved"));
  }
  return cr;
}

RealSetResult RunMiddlebury(const fs::path& par, const SuiteOptions& o) {
  RealSetResult rr;
  rr.name = par.stem().string();
  const auto t0 = std::chrono::steady_clock::now();
  try {
    planner::MiddleburySet set = planner::LoadMiddleburySet(par);
    rr.views = static_cast<int>(set.views.size());
    planner::ReconstructionOptions ro = o.reconstruction;
    ro.ground_plane = false;
    if (set.region) ro.region = *set.region;
    if (ro.silhouette.method == SilhouetteMethod::kAuto) ro.silhouette.method = SilhouetteMethod::kDarkThreshold;
    ro.threads = o.threads;
    const planner::ReconstructionResult r = planner::Reconstruct(set.views, ro);
    rr.topology = r.topology;
    rr.reprojection_iou_mean = r.mean_reprojection_iou;
    rr.reprojection_iou_min = r.min_reprojection_iou;
    rr.self_check = r.self_check;
    rr.hull_iou_mean = r.self_check.hull_iou_mean;
    rr.hull_iou_min = r.self_check.hull_iou_min;
    rr.hull_components = r.self_check.hull_components;
    rr.hull_genus = r.self_check.hull_genus;
  } catch (const std::exception& e) {
    rr.error = e.what();
  }
  rr.seconds = Since(t0);
  struct rusage ru {};
  getrusage(RUSAGE_SELF, &ru);
  rr.peak_rss_mib = static_cast<double>(ru.ru_maxrss) / 1024.0;
  return rr;
}

std::string FormatSuiteTable(const std::vector<CaseResult>& cases, const std::vector<RealSetResult>& real) {
  std::ostringstream s;
  s << fmt::format("{:<15} {:<8} {:<6} | {:>6} | {:>6} {:>6} {:>6} {:>6} | {:>7} | {:>5} {:>5} | {:>6} {:>6} | "
                   "{:>6} {:>6} | {:<9} {:>5} | {:>15} | {}\n",
                   "object", "material", "path", "silIoU", "p90obs", "cmpobs", "p90all", "cmpall", "c/g(tr)", "vol",
                   "volV", "IoUmin", "hullIo", "h.p90o", "h.cmpo", "decision", "time", "NGA deg/mm top4", "targets");
  s << std::string(188, '-') << "\n";
  for (const auto& c : cases) {
    const std::string path = c.path == SilhouetteMethod::kBackground ? "bg" : c.path == SilhouetteMethod::kPredicted ? "pred" : "model";
    if (!c.error.empty()) {
      s << fmt::format("{:<15} {:<8} {:<6} | ERROR: {}\n", c.object, c.material, path, c.error.substr(0, 120));
      continue;
    }
    const auto& f = c.result;
    std::string targets;
    targets += c.topology_ok ? "topo " : "TOPO ";
    targets += c.volume_ok ? "vol " : "VOL ";
    targets += c.not_worse_than_hull ? "hull " : "HULL ";
    targets += c.silhouette_iou_min >= 0.98 ? "sil" : "SIL";
    targets += c.panel.ok ? " nga" : " NGA";
    const std::string nga =
        !c.panel.measured ? "-"
                          : fmt::format("{}{:.1f}/{:.1f} {}/{}", c.panel.truth_ill_defined == c.panel.scan_ill_defined ? "" : "flag ",
                                        c.panel.top_angle_deg, c.panel.top_distance_mm, c.panel.matched_top, c.panel.truth_top);
    // A result that misses a target while the self-check says "ok" is the failure users cannot see.
    if ((!c.topology_ok || !c.volume_ok || !c.not_worse_than_hull) && !c.self_check.degraded()) targets += " UNDETECTED";
    s << fmt::format("{:<15} {:<8} {:<6} | {:6.3f} | {:6.2f} {:6.1f} {:6.2f} {:6.1f} | {:>7} | {:5.2f} {:5.2f} | {:6.3f} "
                     "{:6.3f} | {:6.2f} {:6.1f} | {:<9} {:5.1f} | {:>15} | {}\n",
                     c.object, c.material, path, c.silhouette_iou_min, f.accuracy_p90_observed_mm,
                     100 * f.completeness_observed, f.accuracy_p90_mm, 100 * f.completeness,
                     fmt::format("{}/{}({}/{})", f.components, f.genus, c.truth_components, c.truth_genus),
                     f.volume_ratio, f.volume_ratio_visible, f.truth_mask_iou_min, c.hull.truth_mask_iou_min,
                     c.hull.accuracy_p90_observed_mm, 100 * c.hull.completeness_observed,
                     std::string(c.self_check.fell_back ? "hull" : (c.self_check.colouring_run ? "coloured" : "hull-only")) +
                         (c.self_check.degraded() ? "!" : ""),
                     c.reconstruct_s, nga, targets);
  }
  if (!real.empty()) {
    s << "\nreal photographs (defaults; target: one component, reprojection IoU >= 0.95 in every view)\n";
    for (const auto& r : real) {
      if (!r.error.empty()) {
        s << fmt::format("{:<14} ERROR: {}\n", r.name, r.error);
        continue;
      }
      s << fmt::format("{:<14} {:2d} views | components {} genus {} | reprojection IoU mean {:.3f} min {:.3f} | hull "
                       "{:.3f} / {:.3f} ({} comp, genus {}) | {} | {:.1f} s, peak {:.0f} MiB | {}\n",
                       r.name, r.views, r.topology.components, r.topology.genus, r.reprojection_iou_mean,
                       r.reprojection_iou_min, r.hull_iou_mean, r.hull_iou_min, r.hull_components, r.hull_genus,
                       r.self_check.fell_back ? "fell back to the hull: " + r.self_check.reason : "coloured",
                       r.seconds, r.peak_rss_mib,
                       r.topology.components == 1 && r.reprojection_iou_min >= 0.95 ? "ok" : "TARGET MISSED");
    }
  }
  return s.str();
}

std::string SuiteToJsonText(const std::vector<CaseResult>& cases, const std::vector<RealSetResult>& real) {
  using nlohmann::json;
  auto figures = [](const MeshFigures& f) {
    return json{{"accuracy_p90_mm", f.accuracy_p90_mm},
                {"accuracy_p90_observed_mm", f.accuracy_p90_observed_mm},
                {"completeness", f.completeness},
                {"completeness_observed", f.completeness_observed},
                {"components", f.components},
                {"genus", f.genus},
                {"volume_ratio", f.volume_ratio},
                {"volume_ratio_visible", f.volume_ratio_visible},
                {"reprojection_iou_mean", f.reprojection_iou_mean},
                {"reprojection_iou_min", f.reprojection_iou_min},
                {"truth_mask_iou_mean", f.truth_mask_iou_mean},
                {"truth_mask_iou_min", f.truth_mask_iou_min}};
  };
  json j;
  j["cases"] = json::array();
  for (const auto& c : cases) {
    json e{{"object", c.object},
           {"material", c.material},
           {"path", planner::SilhouetteMethodName(c.path)},
           {"truth", {{"genus", c.truth_genus}, {"components", c.truth_components}, {"volume_m3", c.truth_volume_m3},
                      {"visible_volume_m3", c.visible_truth_volume_m3}}},
           {"seconds", c.reconstruct_s}};
    if (!c.error.empty()) {
      e["error"] = c.error;
    } else {
      e["silhouette_iou"] = {{"mean", c.silhouette_iou_mean}, {"min", c.silhouette_iou_min}};
      e["result"] = figures(c.result);
      e["hull"] = figures(c.hull);
      e["fell_back"] = c.self_check.fell_back;
      e["status"] = c.self_check.degraded() ? "degraded" : "ok";
      e["reason"] = c.self_check.reason;
      e["targets"] = {{"topology", c.topology_ok}, {"volume", c.volume_ok}, {"not_worse_than_hull", c.not_worse_than_hull},
                      {"panel", c.panel.ok}};
      if (c.panel.measured)
        e["panel"] = {{"truth_ill_defined", c.panel.truth_ill_defined}, {"scan_ill_defined", c.panel.scan_ill_defined},
                      {"top_angle_deg", c.panel.top_angle_deg}, {"top_distance_mm", c.panel.top_distance_mm},
                      {"truth_top", c.panel.truth_top}, {"matched_top", c.panel.matched_top}};
      else if (!c.panel.error.empty())
        e["panel"] = {{"error", c.panel.error}};
    }
    j["cases"].push_back(e);
  }
  j["real"] = json::array();
  for (const auto& r : real) {
    json e{{"name", r.name}, {"views", r.views}, {"seconds", r.seconds}, {"peak_rss_mib", r.peak_rss_mib}};
    if (!r.error.empty()) e["error"] = r.error;
    else
      e.update({{"components", r.topology.components}, {"genus", r.topology.genus},
                {"reprojection_iou_mean", r.reprojection_iou_mean}, {"reprojection_iou_min", r.reprojection_iou_min},
                {"hull_iou_mean", r.hull_iou_mean}, {"hull_iou_min", r.hull_iou_min},
                {"fell_back", r.self_check.fell_back}, {"reason", r.self_check.reason}});
    j["real"].push_back(e);
  }
  return j.dump(2);
}

}  // namespace ngarig::eval
