// AprilTag (apriltag 3.3, RAII) and chessboard detection in OpenCV's pixel convention.
#include "ngarig/calib/detect.h"

#include <apriltag/apriltag.h>
#include <apriltag/tag16h5.h>
#include <apriltag/tag25h9.h>
#include <apriltag/tag36h10.h>
#include <apriltag/tag36h11.h>
#include <apriltag/tagCircle21h7.h>
#include <apriltag/tagCircle49h12.h>
#include <apriltag/tagCustom48h12.h>
#include <apriltag/tagStandard41h12.h>
#include <apriltag/tagStandard52h13.h>
#include <spdlog/spdlog.h>

#include <cerrno>
#include <cmath>
#include <cstring>
#include <algorithm>
#include <map>
#include <Eigen/Eigenvalues>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <set>
#include <stdexcept>

namespace ngarig::calib {

void DetectorOptions::Check() const {
  auto bad = [](const std::string& f, const std::string& range) {
    throw InputError("DetectorOptions." + f + " must be " + range);
  };
  if (!(decimation >= 1 && decimation <= 8)) bad("decimation", "in 1..8");
  if (!(sigma_px >= 0 && sigma_px <= 5)) bad("sigma_px", "in 0..5 px");
  if (threads < 1 || threads > 64) bad("threads", "in 1..64");
  if (!(decode_sharpening >= 0 && decode_sharpening <= 1)) bad("decode_sharpening", "in 0..1");
  if (max_hamming < 0 || max_hamming > 2) bad("max_hamming", "in 0..2");
  if (subpix_window_px < 1 || subpix_window_px > 10) bad("subpix_window_px", "in 1..10");
  if (!(max_variant_difference_px >= 0.1 && max_variant_difference_px <= 50))
    bad("max_variant_difference_px", "in 0.1..50 px");
}

std::string DetectImageName(DetectImage image) {
  switch (image) {
    case DetectImage::kBoth: return "both";
    case DetectImage::kLinearised: return "linearised";
    case DetectImage::kRaw: return "raw";
  }
  return "both";
}

DetectImage DetectImageFromName(const std::string& name) {
  for (DetectImage d : {DetectImage::kBoth, DetectImage::kLinearised, DetectImage::kRaw})
    if (DetectImageName(d) == name) return d;
  throw InputError("the detection image must be one of both, linearised, raw (got '" + name + "')");
}

double TagDetection::MinEdgePx() const {
  double m = 1e300;
  for (int k = 0; k < 4; ++k) m = std::min(m, (corners_px[(k + 1) % 4] - corners_px[k]).norm());
  return m;
}

void ChessboardTarget::Check() const {
  if (cols < 2 || cols > 100 || rows < 2 || rows > 100)
    throw InputError("ChessboardTarget: cols and rows (inner corners) must be in 2..100");
  if (!(square_m > 0 && square_m < 10)) throw InputError("ChessboardTarget.square_m must be in (0, 10) m");
}

namespace {

struct FamilyFns {
  apriltag_family_t* (*create)();
  void (*destroy)(apriltag_family_t*);
};

FamilyFns Fns(TagFamily f) {
  switch (f) {
    case TagFamily::kTag36h11: return {tag36h11_create, tag36h11_destroy};
    case TagFamily::kTag36h10: return {tag36h10_create, tag36h10_destroy};
    case TagFamily::kTag25h9: return {tag25h9_create, tag25h9_destroy};
    case TagFamily::kTag16h5: return {tag16h5_create, tag16h5_destroy};
    case TagFamily::kTagStandard41h12: return {tagStandard41h12_create, tagStandard41h12_destroy};
    case TagFamily::kTagStandard52h13: return {tagStandard52h13_create, tagStandard52h13_destroy};
    case TagFamily::kTagCircle21h7: return {tagCircle21h7_create, tagCircle21h7_destroy};
    case TagFamily::kTagCircle49h12: return {tagCircle49h12_create, tagCircle49h12_destroy};
    case TagFamily::kTagCustom48h12: return {tagCustom48h12_create, tagCustom48h12_destroy};
  }
  throw InputError("unknown tag family");
}

cv::Mat ToGray(const cv::Mat& image) {
  if (image.empty()) throw InputError("tag detection: the image is empty");
  if (image.depth() != CV_8U || (image.channels() != 1 && image.channels() != 3))
    throw InputError("tag detection: the image must be 8-bit with 1 or 3 channels (got type " +
                     std::to_string(image.type()) + ")");
  cv::Mat g;
  if (image.channels() == 3)
    cv::cvtColor(image, g, cv::COLOR_BGR2GRAY);
  else
    g = image;
  return g;
}

const cv::Mat& SrgbToLinearLut() {
  static const cv::Mat lut = [] {
    cv::Mat l(1, 256, CV_8U);
    for (int i = 0; i < 256; ++i) {
      const double v = i / 255.0;
      const double lin = v <= 0.04045 ? v / 12.92 : std::pow((v + 0.055) / 1.055, 2.4);
      l.at<uint8_t>(i) = cv::saturate_cast<uint8_t>(255.0 * lin + 0.5);
    }
    return l;
  }();
  return lut;
}

}  // namespace

cv::Mat LinearisedGray(const cv::Mat& image) {
  cv::Mat lin;
  cv::LUT(ToGray(image), SrgbToLinearLut(), lin);
  return lin;
}

struct TagDetector::Impl {
  FamilyFns fns{};
  apriltag_family_t* family = nullptr;
  apriltag_detector_t* td = nullptr;
  ~Impl() {
    if (td) apriltag_detector_destroy(td);
    if (family) fns.destroy(family);
  }
};

TagDetector::TagDetector(const DetectorOptions& options) : impl_(std::make_unique<Impl>()), options_(options) {
  options_.Check();
  impl_->fns = Fns(options_.family);
  errno = 0;
  impl_->family = impl_->fns.create();
  if (!impl_->family) throw std::runtime_error("apriltag: could not create the tag family " + FamilyInfo(options_.family).name);
  impl_->td = apriltag_detector_create();
  if (!impl_->td) throw std::runtime_error("apriltag: apriltag_detector_create failed");
  errno = 0;
  apriltag_detector_add_family_bits(impl_->td, impl_->family, options_.max_hamming);
  if (errno != 0)  // apriltag sets ENOMEM when the decode table cannot be allocated
    throw std::runtime_error("apriltag: adding family " + FamilyInfo(options_.family).name + " with max_hamming " +
                             std::to_string(options_.max_hamming) + " failed: " + std::strerror(errno) +
                             " (lower DetectorOptions.max_hamming)");
  if (zarray_size(impl_->td->tag_families) != 1)
    throw std::runtime_error("apriltag: the family was not added (lower DetectorOptions.max_hamming)");
  impl_->td->quad_decimate = static_cast<float>(options_.decimation);
  impl_->td->quad_sigma = static_cast<float>(options_.sigma_px);
  impl_->td->nthreads = options_.threads;
  impl_->td->refine_edges = options_.refine_edges;
  impl_->td->decode_sharpening = options_.decode_sharpening;
}

TagDetector::~TagDetector() = default;

Eigen::Vector2d TagDetector::ConventionOffset(double decimation) {
  // apriltag 3.3 puts pixel (0, 0)'s centre at (0.5, 0.5) at quad_decimate 1 (measured: +0.50 +- 0.01 px on
  // the sim). With decimation it scales the quad found on the decimated image as (p - 0.5) * d + 0.5 for
  // d != 1.5 and p * d for d == 1.5; the decoded quad is then refined on the full image (refine_edges) which
  // pulls the corners back to within ~0.05 px of the d = 1 convention (tests/calib/detect_test.cc measures
  // each). The fixed -0.5 holds at d = 1, 2 and 3 within the test's tolerance.
  (void)decimation;
  return Eigen::Vector2d(-0.5, -0.5);
}

std::vector<TagDetection> TagDetector::DetectRaw(const cv::Mat& gray_in) const {
  const cv::Mat& gray = gray_in;  // image_u8_t carries the stride
  if (gray.empty() || gray.type() != CV_8UC1) throw InputError("apriltag: DetectRaw needs an 8-bit grey image");
  image_u8_t im{gray.cols, gray.rows, static_cast<int32_t>(gray.step), gray.data};
  errno = 0;
  zarray_t* dets = apriltag_detector_detect(impl_->td, &im);
  const int err = errno;
  if (!dets) throw std::runtime_error("apriltag: apriltag_detector_detect returned nothing");
  std::vector<TagDetection> out;
  for (int i = 0; i < zarray_size(dets); ++i) {
    apriltag_detection_t* d = nullptr;
    zarray_get(dets, i, &d);
    TagDetection t;
    t.id = d->id;
    t.hamming = d->hamming;
    t.decision_margin = d->decision_margin;
    for (int k = 0; k < 4; ++k) t.corners_px[k] = Eigen::Vector2d(d->p[k][0], d->p[k][1]);
    out.push_back(t);
  }
  apriltag_detections_destroy(dets);
  // apriltag 3.3 sets errno (e.g. EAGAIN when the worker pool could not start, ENOMEM) and may return
  // an empty list; say so instead of returning "no tags".
  if (err != 0 && err != ENOENT && out.empty())
    throw std::runtime_error(std::string("apriltag: detection failed: ") + std::strerror(err) +
                             " (check DetectorOptions.threads and the memory available)");
  return out;
}

namespace {

// Every detection of `raw` paired with the nearest unclaimed detection of `lin` of the same id whose
// centre is within half the tag's shortest edge (the same physical tag); pairs become one kBoth
// detection (linearised corners), the rest stay single. Order: the linearised image's, then raw-only.
std::vector<TagDetection> MergeVariants(std::vector<TagDetection> lin, std::vector<TagDetection> raw, double max_diff_px) {
  for (auto& t : lin) t.found_in = DetectImage::kLinearised;
  for (auto& t : raw) t.found_in = DetectImage::kRaw;
  std::vector<bool> raw_used(raw.size(), false);
  for (auto& l : lin) {
    int best = -1;
    double bd = 0.5 * std::min(l.MinEdgePx(), 1e9);
    for (std::size_t j = 0; j < raw.size(); ++j) {
      if (raw_used[j] || raw[j].id != l.id) continue;
      const double d = (raw[j].Centre() - l.Centre()).norm();
      if (d < bd) {
        bd = d;
        best = static_cast<int>(j);
      }
    }
    if (best < 0) continue;
    raw_used[static_cast<std::size_t>(best)] = true;
    const TagDetection& r = raw[static_cast<std::size_t>(best)];
    double diff = 0;
    for (int k = 0; k < 4; ++k) diff = std::max(diff, (r.corners_px[k] - l.corners_px[k]).norm());
    l.found_in = DetectImage::kBoth;
    l.variant_difference_px = diff;
    l.inconsistent = diff > max_diff_px;
  }
  for (std::size_t j = 0; j < raw.size(); ++j)
    if (!raw_used[j]) lin.push_back(raw[j]);
  return lin;
}

}  // namespace

namespace {

double Bilinear(const cv::Mat& g, double x, double y) {
  const int x0 = static_cast<int>(std::floor(x)), y0 = static_cast<int>(std::floor(y));
  if (x0 < 0 || y0 < 0 || x0 + 1 >= g.cols || y0 + 1 >= g.rows) return -1;
  const double fx = x - x0, fy = y - y0;
  const uint8_t* r0 = g.ptr<uint8_t>(y0);
  const uint8_t* r1 = g.ptr<uint8_t>(y0 + 1);
  return (1 - fy) * ((1 - fx) * r0[x0] + fx * r0[x0 + 1]) + fy * ((1 - fx) * r1[x0] + fx * r1[x0 + 1]);
}

}  // namespace

// Each edge of the quad is straight in the undistorted image (through `camera`, or the image itself when
// none is given). Along the middle 80 % of each edge, samples search the image along the edge's normal
// within `reach_px` for the edge: the centroid of the gradient magnitude (as apriltag's refine_edges; under
// a symmetric blur it is the edge itself). The samples are undistorted, a straight line is fitted to each
// edge (weighted by the gradient), and the corners are where the lines meet, distorted back.
bool RefineQuadEdges(const cv::Mat& gray, std::array<Eigen::Vector2d, 4>& corners, double reach_px,
                     const CameraIntrinsics* camera, EdgeGradient gradient) {
  const bool rising_only = gradient == EdgeGradient::kRising;
  auto undist = [&](const Eigen::Vector2d& px) -> Eigen::Vector2d {
    if (!camera) return px;
    const Eigen::Vector3d r = camera->Unproject(px);
    return r.head<2>() / r.z();
  };
  auto dist = [&](const Eigen::Vector2d& u) -> std::optional<Eigen::Vector2d> {
    if (!camera) return u;
    return camera->Project(Eigen::Vector3d(u.x(), u.y(), 1.0));
  };
  std::array<Eigen::Vector2d, 4> u;
  for (int k = 0; k < 4; ++k) u[static_cast<std::size_t>(k)] = undist(corners[static_cast<std::size_t>(k)]);
  std::array<Eigen::Vector3d, 4> line;  // a x + b y + c = 0 in undistorted coordinates, (a, b) unit
  constexpr double step = 0.25;
  const int m = static_cast<int>(std::ceil(reach_px / step)) + 1;
  std::vector<double> v(static_cast<std::size_t>(2 * m + 1));
  for (int k = 0; k < 4; ++k) {
    const Eigen::Vector2d p0 = corners[static_cast<std::size_t>(k)], p1 = corners[static_cast<std::size_t>((k + 1) % 4)];
    const Eigen::Vector2d u0 = u[static_cast<std::size_t>(k)], u1 = u[static_cast<std::size_t>((k + 1) % 4)];
    const int samples = std::clamp(static_cast<int>((p1 - p0).norm() / 2), 4, 40);
    std::vector<Eigen::Vector2d> pts;
    std::vector<double> wts;
    for (int i = 0; i < samples; ++i) {
      const double f = 0.1 + 0.8 * (i + 0.5) / samples, df = 0.5 / samples;
      const auto q = dist(u0 + f * (u1 - u0));
      const auto qa = dist(u0 + (f - df) * (u1 - u0)), qb = dist(u0 + (f + df) * (u1 - u0));
      if (!q || !qa || !qb || (*qb - *qa).norm() < 1e-9) continue;
      const Eigen::Vector2d d = (*qb - *qa).normalized(), nrm(-d.y(), d.x());  // the curved edge's normal here
      bool ok = true;
      for (int j = -m; j <= m && ok; ++j) {
        const Eigen::Vector2d r = *q + j * step * nrm;
        v[static_cast<std::size_t>(j + m)] = Bilinear(gray, r.x(), r.y());
        ok = v[static_cast<std::size_t>(j + m)] >= 0;
      }
      if (!ok) continue;
      // the gradient's sign across this edge: the one of the larger end-to-end difference
      const double sign = v.back() >= v.front() ? 1 : -1;
      double sg = 0, sgx = 0, gmax = 0;
      auto grad = [&](int j) {
        const std::size_t w = static_cast<std::size_t>(j + m);
        return sign * (v[w + 1] - v[w - 1]) / (2 * step);
      };
      if (rising_only) {
        for (int j = -m + 1; j <= m - 1; ++j) {
          const double g = grad(j);
          if (g <= 0 || std::abs(j * step) > reach_px) continue;
          sg += g;
          sgx += g * j * step;
          gmax = std::max(gmax, g);
        }
      } else {
        // Signed, outward from the peak on each side, stopping at a strong opposite gradient (below a
        // quarter of the peak: the next edge of a narrow border seen obliquely, not the ringing's dip).
        int jp = 0;
        for (int j = -m + 1; j <= m - 1; ++j) {
          const double g = grad(j);
          if (std::abs(j * step) <= reach_px && g > gmax) {
            gmax = g;
            jp = j;
          }
        }
        for (int dir : {1, -1})
          for (int j = dir > 0 ? jp : jp - 1; j >= -m + 1 && j <= m - 1 && std::abs(j * step) <= reach_px; j += dir) {
            const double g = grad(j);
            if (g < -0.25 * gmax) break;
            sg += g;
            sgx += g * j * step;
          }
      }
      if (sg <= 0 || gmax * 2 < 4) continue;  // no edge here (less than 4 grey levels a pixel)
      const auto found = *q + (sgx / sg) * nrm;
      pts.push_back(undist(found));
      wts.push_back(sg);
    }
    if (pts.size() < 4) return false;
    Eigen::Vector2d mean = Eigen::Vector2d::Zero();
    double ws = 0;
    for (std::size_t i = 0; i < pts.size(); ++i) {
      mean += wts[i] * pts[i];
      ws += wts[i];
    }
    mean /= ws;
    Eigen::Matrix2d C = Eigen::Matrix2d::Zero();
    for (std::size_t i = 0; i < pts.size(); ++i) C += wts[i] * (pts[i] - mean) * (pts[i] - mean).transpose();
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> es(C);
    const Eigen::Vector2d n = es.eigenvectors().col(0);  // the smallest spread: the normal
    line[static_cast<std::size_t>(k)] = Eigen::Vector3d(n.x(), n.y(), -n.dot(mean));
  }
  std::array<Eigen::Vector2d, 4> out;
  for (int k = 0; k < 4; ++k) {
    // corner k is where edge k-1 (corner k-1 -> k) meets edge k (corner k -> k+1)
    const Eigen::Vector3d x = line[static_cast<std::size_t>((k + 3) % 4)].cross(line[static_cast<std::size_t>(k)]);
    if (std::abs(x.z()) < 1e-12) return false;
    const auto c = dist(Eigen::Vector2d(x.head<2>() / x.z()));
    if (!c || (*c - corners[static_cast<std::size_t>(k)]).norm() > reach_px) return false;
    out[static_cast<std::size_t>(k)] = *c;
  }
  corners = out;
  return true;
}

std::vector<TagDetection> TagDetector::Detect(const cv::Mat& image) const {
  cv::Mat gray = ToGray(image);
  if (!gray.isContinuous()) gray = gray.clone();
  cv::Mat lin;
  if (options_.image != DetectImage::kRaw) {
    cv::LUT(gray, SrgbToLinearLut(), lin);
  }
  std::vector<TagDetection> tags;
  switch (options_.image) {
    case DetectImage::kLinearised:
      tags = DetectRaw(lin);
      for (auto& t : tags) t.found_in = DetectImage::kLinearised;
      break;
    case DetectImage::kRaw:
      tags = DetectRaw(gray);
      break;
    case DetectImage::kBoth:
      // corners compared after the same offset, so the order of offset and merge does not matter
      tags = MergeVariants(DetectRaw(lin), DetectRaw(gray), options_.max_variant_difference_px);
      break;
  }
  const Eigen::Vector2d off = ConventionOffset(options_.decimation);
  for (auto& t : tags)
    for (auto& c : t.corners_px) c += off;
  // Every tag's edges refitted (in OpenCV's convention, as RefineQuadEdges samples the image) on the
  // linearised image, or on the raw one when that is all the options allow; under kBoth without
  // refit_edges, the tags only the raw image decoded still are (their raw corners carry the sRGB bias).
  for (auto& t : tags)
    if (options_.refit_edges || (options_.image == DetectImage::kBoth && t.found_in == DetectImage::kRaw))
      t.edges_refitted = RefineQuadEdges(options_.image == DetectImage::kRaw ? gray : lin, t.corners_px,
                                         std::clamp(0.05 * t.MinEdgePx(), 1.0, 2.0), nullptr);
  if (options_.subpix && !tags.empty()) {
    // each tag refined on the image its corners came from
    for (const bool on_lin : {true, false}) {
      std::vector<cv::Point2f> pts;
      std::vector<TagDetection*> of;
      for (auto& t : tags) {
        if ((t.found_in != DetectImage::kRaw) != on_lin) continue;
        of.push_back(&t);
        for (const auto& c : t.corners_px) pts.emplace_back(static_cast<float>(c.x()), static_cast<float>(c.y()));
      }
      if (pts.empty()) continue;
      const int w = options_.subpix_window_px;
      cv::cornerSubPix(on_lin ? lin : gray, pts, cv::Size(w, w), cv::Size(-1, -1),
                       cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 40, 0.001));
      std::size_t i = 0;
      for (TagDetection* t : of)
        for (auto& c : t->corners_px) {
          const Eigen::Vector2d p(pts[i].x, pts[i].y);
          ++i;
          if ((p - c).norm() < w) c = p;  // a corner that ran away keeps apriltag's position
        }
    }
  }
  return tags;
}

FrameTags FilterForLayout(const std::vector<TagDetection>& found, const BoardLayout& layout, int width_px,
                          int height_px, double border_px) {
  FrameTags out;
  std::map<int, LayoutTag> by_id;
  for (const auto& t : layout.AllTags()) by_id[t.id] = t;
  out.verdicts.reserve(found.size());
  for (const auto& t : found) {
    TagVerdict v;
    v.tag = t;
    const auto it = by_id.find(t.id);
    if (it != by_id.end()) v.board = it->second.board;
    bool near = false;
    for (const auto& c : t.corners_px)
      near |= c.x() < border_px - 0.5 || c.y() < border_px - 0.5 || c.x() > width_px - 0.5 - border_px ||
              c.y() > height_px - 0.5 - border_px;
    if (v.board < 0)
      v.reason = "on no board of the layout";
    else if (t.inconsistent)
      v.reason = fmt::format("the linearised and raw decodings disagree by {:.2f} px (max_variant_difference_px)",
                             t.variant_difference_px);
    else if (near)
      v.reason = fmt::format("a corner within {} px of the image border", border_px);
    v.kept = v.reason.empty();
    out.verdicts.push_back(std::move(v));
  }
  // Repeated ids: keep the copy that fits its board's other (unique) tags, if exactly one does.
  std::map<int, std::vector<std::size_t>> copies;
  for (std::size_t i = 0; i < out.verdicts.size(); ++i)
    if (out.verdicts[i].kept) copies[out.verdicts[i].tag.id].push_back(i);
  for (const auto& [id, idx] : copies) {
    if (idx.size() < 2) continue;
    const int board = out.verdicts[idx[0]].board;
    std::vector<cv::Point2f> src, dst;  // board frame (m) -> image (px), from the board's unique tags
    for (const auto& [oid, oidx] : copies) {
      if (oid == id || oidx.size() != 1 || out.verdicts[oidx[0]].board != board) continue;
      const auto& lt = by_id.at(oid);
      for (int k = 0; k < 4; ++k) {
        src.emplace_back(static_cast<float>(lt.tag.corners[k].x()), static_cast<float>(lt.tag.corners[k].y()));
        const auto& c = out.verdicts[oidx[0]].tag.corners_px[k];
        dst.emplace_back(static_cast<float>(c.x()), static_cast<float>(c.y()));
      }
    }
    std::vector<std::size_t> fit;
    std::string how = fmt::format("board {} has fewer than 2 other tags in view to tell the copies apart",
                                  layout.boards[static_cast<std::size_t>(board)].name);
    if (src.size() >= 8) {
      const cv::Mat H = cv::findHomography(src, dst, 0);
      if (!H.empty()) {
        const auto& lt = by_id.at(id);
        for (std::size_t i : idx) {
          const TagDetection& t = out.verdicts[i].tag;
          std::vector<cv::Point2f> in, pr;
          for (int k = 0; k < 4; ++k)
            in.emplace_back(static_cast<float>(lt.tag.corners[k].x()), static_cast<float>(lt.tag.corners[k].y()));
          cv::perspectiveTransform(in, pr, H);
          double err = 0;
          for (int k = 0; k < 4; ++k)
            err = std::max(err, (Eigen::Vector2d(pr[k].x, pr[k].y) - t.corners_px[k]).norm());
          if (err <= std::max(3.0, 0.25 * t.MinEdgePx())) fit.push_back(i);
        }
        how = fit.empty() ? fmt::format("no copy fits board {}'s other tags",
                                        layout.boards[static_cast<std::size_t>(board)].name)
                          : fmt::format("{} copies fit board {}'s other tags", fit.size(),
                                        layout.boards[static_cast<std::size_t>(board)].name);
      }
    }
    for (std::size_t i : idx) {
      auto& v = out.verdicts[i];
      if (fit.size() == 1 && fit[0] == i) continue;
      v.kept = false;
      v.reason = fit.size() == 1 ? fmt::format("id seen {} times in one frame: the copy that fits board {}'s other tags is kept, not this one",
                                               idx.size(), layout.boards[static_cast<std::size_t>(board)].name)
                                 : fmt::format("id seen {} times in one frame: all dropped ({})", idx.size(), how);
    }
  }
  std::set<int> warned_repeat;
  for (const auto& v : out.verdicts) {
    if (v.kept) {
      out.tags.push_back(v.tag);
      continue;
    }
    if (v.reason.rfind("id seen", 0) == 0) {  // one warning per repeated id
      if (!warned_repeat.insert(v.tag.id).second) continue;
      out.warnings.push_back(fmt::format("tag {} {}", v.tag.id, v.reason.substr(3)));
      continue;
    }
    out.warnings.push_back(fmt::format("tag {} dropped: {}", v.tag.id, v.reason));
  }
  return out;
}

std::vector<Correspondence> TagCorrespondences(const FrameTags& frame, const BoardLayout& layout, bool in_board_frame) {
  std::map<int, LayoutTag> by_id;
  for (const auto& t : layout.AllTags()) by_id[t.id] = t;
  std::vector<Correspondence> out;
  for (const auto& d : frame.tags) {
    const auto it = by_id.find(d.id);
    if (it == by_id.end()) continue;
    for (int k = 0; k < 4; ++k) {
      Correspondence c;
      c.point_m = in_board_frame ? it->second.tag.corners[k] : it->second.corners_table[k];
      c.pixel = d.corners_px[k];
      c.board = it->second.board;
      c.tag = d.id;
      out.push_back(c);
    }
  }
  return out;
}

std::optional<std::vector<Correspondence>> DetectChessboard(const cv::Mat& image, const ChessboardTarget& target) {
  target.Check();
  const cv::Mat gray = ToGray(image);
  std::vector<cv::Point2f> pts;
  const cv::Size size(target.cols, target.rows);
  if (!cv::findChessboardCorners(gray, size, pts,
                                 cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE | cv::CALIB_CB_FAST_CHECK))
    return std::nullopt;
  cv::cornerSubPix(gray, pts, cv::Size(11, 11), cv::Size(-1, -1),
                   cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 30, 0.0001));
  std::vector<Correspondence> out;
  for (int r = 0; r < target.rows; ++r)
    for (int c = 0; c < target.cols; ++c) {
      Correspondence k;
      k.point_m = Eigen::Vector3d(c * target.square_m, r * target.square_m, 0);
      const auto& p = pts[static_cast<std::size_t>(r * target.cols + c)];
      k.pixel = Eigen::Vector2d(p.x, p.y);  // OpenCV's own convention: nothing to convert
      out.push_back(k);
    }
  return out;
}

}  // namespace ngarig::calib
