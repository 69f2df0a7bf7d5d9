#include "ngarig/planner/silhouette.h"

#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>
#include <opencv2/imgproc.hpp>

#include "parallel.h"
#include "silhouette_impl.h"

namespace ngarig::planner {
namespace {

cv::Mat Disc(int r) { return cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(2 * r + 1, 2 * r + 1)); }

// The frame's noise against its background frame, measured on the pixels the object cannot cover
// (outside `outside == 0`): per channel a gain (exposure or light drift between the passes) and, per
// background brightness bin, the robust (MAD) standard deviation of the difference. The difference of
// two noisy frames, so it holds both frames' noise.
struct DifferenceNoise {
  static constexpr int kBins = 8;  // over the background's level, 32 levels each
  float gain[3] = {1, 1, 1};
  float sigma[3][kBins];
  float Sigma(int c, float level) const { return sigma[c][std::clamp(static_cast<int>(level) / 32, 0, kBins - 1)]; }
};

DifferenceNoise MeasureDifferenceNoise(const cv::Mat& img, const cv::Mat& bg, const cv::Mat& region) {
  DifferenceNoise n;
  // Sample every other pixel outside the region (all pixels when the region covers too much).
  std::size_t outside = static_cast<std::size_t>(img.total()) - static_cast<std::size_t>(cv::countNonZero(region));
  const bool use_region = outside > img.total() / 10;
  auto for_each_sample = [&](auto&& f) {
    for (int y = 0; y < img.rows; y += 2) {
      const auto* I = img.ptr<cv::Vec3b>(y);
      const auto* B = bg.ptr<cv::Vec3b>(y);
      const auto* r = region.ptr<uint8_t>(y);
      for (int x = 0; x < img.cols; x += 2)
        if (!use_region || !r[x]) f(I[x], B[x]);
    }
  };
  std::vector<float> ratio[3];
  for_each_sample([&](const cv::Vec3b& I, const cv::Vec3b& B) {
    for (int c = 0; c < 3; ++c)
      if (B[c] >= 24 && B[c] <= 240) ratio[c].push_back(static_cast<float>(I[c]) / B[c]);
  });
  for (int c = 0; c < 3; ++c)
    if (ratio[c].size() > 100) {
      auto mid = ratio[c].begin() + static_cast<long>(ratio[c].size() / 2);
      std::nth_element(ratio[c].begin(), mid, ratio[c].end());
      n.gain[c] = std::clamp(*mid, 0.5f, 2.0f);
    }
  std::vector<float> dev[3][DifferenceNoise::kBins];
  for_each_sample([&](const cv::Vec3b& I, const cv::Vec3b& B) {
    for (int c = 0; c < 3; ++c)
      dev[c][std::min(B[c] / 32, DifferenceNoise::kBins - 1)].push_back(
          std::abs(static_cast<float>(I[c]) - n.gain[c] * B[c]));
  });
  for (int c = 0; c < 3; ++c) {
    // MAD per bin where it has enough pixels; empty bins take the nearest measured one.
    float measured[DifferenceNoise::kBins];
    bool have[DifferenceNoise::kBins];
    for (int b = 0; b < DifferenceNoise::kBins; ++b) {
      auto& v = dev[c][b];
      have[b] = v.size() >= 200;
      if (!have[b]) continue;
      auto mid = v.begin() + static_cast<long>(v.size() / 2);
      std::nth_element(v.begin(), mid, v.end());
      // 1.4826 MAD = sigma for Gaussian noise; at least one level (8-bit quantisation of two frames).
      measured[b] = std::max(1.0f, 1.4826f * *mid);
    }
    for (int b = 0; b < DifferenceNoise::kBins; ++b) {
      int best = -1;
      for (int d = 0; d < DifferenceNoise::kBins && best < 0; ++d) {
        if (b - d >= 0 && have[b - d]) best = b - d;
        else if (b + d < DifferenceNoise::kBins && have[b + d]) best = b + d;
      }
      n.sigma[c][b] = best >= 0 ? measured[best] : 3.0f;
    }
  }
  return n;
}

}  // namespace

namespace detail {

// Background difference, inclusive: a pixel is object when its colour differs from the background
// frame's (after the measured gain) by more than the measured noise explains. The statistic is the
// squared, noise-normalised channel differences averaged over the channels (a chi-square per degree
// of freedom, 1 on average for noise): object where the median of it over the pixel's 3 x 3
// neighbourhood exceeds background_chi2 (weak but coherent differences: a dark object over a dark
// plate), or the pixel's own value exceeds 3 x background_chi2 (a thin part). Along the edge a pixel
// stays object only when its colour lies at least half way from the background's to the object's
// next to it (the pixel is at least half covered, as the true masks are defined). Shadow-like pixels
// (the background darkened by one factor) are background unless background_inclusive: under an
// overhang every view sees the shadow, so the hull cannot rule it out (measured on the teapot: the
// band under the bulge, 900 - 1500 px per view); the object pixels the rule loses come back through
// the other views (RepairSilhouettes in reconstruct.cc).
cv::Mat BackgroundDifference(const cv::Mat& img, const cv::Mat& bg, const cv::Mat& measured_outside,
                             const SilhouetteOptions& o) {
  const DifferenceNoise n = MeasureDifferenceNoise(img, bg, measured_outside);
  cv::Mat d2(img.size(), CV_32FC1);
  cv::Mat expected(img.size(), CV_32FC3);  // the background frame after the gain
  for (int y = 0; y < img.rows; ++y) {
    const auto* I = img.ptr<cv::Vec3b>(y);
    const auto* B = bg.ptr<cv::Vec3b>(y);
    auto* d = d2.ptr<float>(y);
    auto* e = expected.ptr<cv::Vec3f>(y);
    for (int x = 0; x < img.cols; ++x) {
      float s = 0;
      for (int c = 0; c < 3; ++c) {
        e[x][c] = n.gain[c] * B[x][c];
        const float r = (static_cast<float>(I[x][c]) - e[x][c]) / n.Sigma(c, B[x][c]);
        s += r * r;
      }
      d[x] = s * (1.0f / 3);
    }
  }
  cv::Mat med;
  cv::medianBlur(d2, med, 3);
  const float t = static_cast<float>(o.background_chi2);
  cv::Mat mask = (med > t) | (d2 > 3 * t);
  if (!o.background_inclusive) {
    // Shadows: the least-squares factor a with I = a * expected, and the residual's chi-square (the
    // noise at the shadowed level) below the same threshold.
    const float rmin = static_cast<float>(o.shadow_min_ratio), rmax = static_cast<float>(o.shadow_max_ratio);
    for (int y = 0; y < img.rows; ++y) {
      const auto* I = img.ptr<cv::Vec3b>(y);
      const auto* E = expected.ptr<cv::Vec3f>(y);
      auto* m = mask.ptr<uint8_t>(y);
      for (int x = 0; x < img.cols; ++x) {
        if (!m[x]) continue;
        float ie = 0, ee = 0;
        for (int c = 0; c < 3; ++c) {
          ie += I[x][c] * E[x][c];
          ee += E[x][c] * E[x][c];
        }
        if (ee < 1) continue;
        const float a = ie / ee;
        if (a < rmin || a > rmax) continue;
        float s = 0;
        for (int c = 0; c < 3; ++c) {
          // The noise at the shadowed level, and 4 % of the level for the light's colour (a shadow
          // is lit by the ambient light only, which need not have the key light's colour).
          const float sigma = n.Sigma(c, static_cast<float>(I[x][c])), tint = 0.04f * a * E[x][c];
          const float r = static_cast<float>(I[x][c]) - a * E[x][c];
          s += r * r / (sigma * sigma + tint * tint);
        }
        if (s * (1.0f / 3) < t) m[x] = 0;
      }
    }
  }
  // Edge pixels: at least half covered. The object's colour next to a pixel is the mean of the mask's
  // pixels two or more pixels inside it, within 5 x 5.
  cv::Mat inner, band, imgf, sum, cnt;
  cv::erode(mask, inner, Disc(2));
  cv::erode(mask, band, Disc(1));
  band = mask & ~band;
  img.convertTo(imgf, CV_32FC3);
  cv::Mat inner_f;
  inner.convertTo(inner_f, CV_32FC1, 1.0 / 255);
  std::vector<cv::Mat> ch;
  cv::split(imgf, ch);
  for (auto& c : ch) c = c.mul(inner_f);
  cv::merge(ch, sum);
  cv::boxFilter(sum, sum, CV_32FC3, cv::Size(5, 5), cv::Point(-1, -1), false);
  cv::boxFilter(inner_f, cnt, CV_32FC1, cv::Size(5, 5), cv::Point(-1, -1), false);
  for (int y = 0; y < img.rows; ++y) {
    const auto* bd = band.ptr<uint8_t>(y);
    const auto* I = imgf.ptr<cv::Vec3f>(y);
    const auto* E = expected.ptr<cv::Vec3f>(y);
    const auto* S = sum.ptr<cv::Vec3f>(y);
    const auto* C = cnt.ptr<float>(y);
    auto* m = mask.ptr<uint8_t>(y);
    for (int x = 0; x < img.cols; ++x) {
      if (!bd[x] || C[x] < 0.5f) continue;
      const cv::Vec3f obj = S[x] * (1.0f / C[x]);
      const cv::Vec3f ob = obj - E[x], ib = I[x] - E[x];
      const float den = ob.dot(ob);
      // Only where object and background differ clearly (else the estimate is noise).
      if (den < 9 * 3 * n.Sigma(1, 128) * n.Sigma(1, 128)) continue;
      if (ib.dot(ob) / den < 0.5f) m[x] = 0;
    }
  }
  return mask;
}

// Pixels the object's region (a cylinder about the table's z axis) can cover: its projection, convex
// up to distortion, filled and dilated a little.
cv::Mat ObjectRegionMask(const CalibratedView& v, const SilhouetteOptions& o) {
  const Eigen::Isometry3d camera_from_table = v.table_from_camera.inverse();
  std::vector<cv::Point> pts;
  const int n = 96;
  for (int ring = 0; ring < 2; ++ring) {
    const double z = ring ? o.region_height_m : 0.0;
    for (int i = 0; i < n; ++i) {
      const double a = 2 * std::numbers::pi * i / n;
      const Eigen::Vector3d p(o.region_radius_m * std::cos(a), o.region_radius_m * std::sin(a), z);
      const auto px = v.camera.Project(camera_from_table * p);
      if (!px) continue;
      pts.emplace_back(static_cast<int>(std::lround(std::clamp(px->x(), -1e5, 1e5))),
                       static_cast<int>(std::lround(std::clamp(px->y(), -1e5, 1e5))));
    }
  }
  cv::Mat region(v.image.size(), CV_8UC1, cv::Scalar(0));
  if (pts.size() < 3 || static_cast<int>(pts.size()) < 2 * n) {
    region.setTo(255);  // the camera is inside or behind the region: no certain background
    return region;
  }
  std::vector<cv::Point> hull;
  cv::convexHull(pts, hull);
  cv::fillConvexPoly(region, hull, cv::Scalar(255));
  cv::dilate(region, region, Disc(4));
  return region;
}

ColourDensity::ColourDensity(int levels_per_bin)
    : shift_(levels_per_bin == 8 ? 3 : 4), bins_(256 >> shift_),
      counts_(static_cast<std::size_t>(bins_ * bins_ * bins_), 0.0) {}

void ColourDensity::Add(const ColourDensity& other) {
  for (std::size_t k = 0; k < counts_.size(); ++k) counts_[k] += other.counts_[k];
}

bool ColourDensity::Empty() const {
  return std::all_of(counts_.begin(), counts_.end(), [](double c) { return c == 0; });
}

void ColourDensity::Finish(double min_probability) {
  smooth_.assign(counts_.size(), 0.0);
  const int kBins = bins_;
  for (int b2 = 0; b2 < kBins; ++b2)
    for (int b1 = 0; b1 < kBins; ++b1)
      for (int b0 = 0; b0 < kBins; ++b0) {
        double s = 0;
        for (int d2 = -1; d2 <= 1; ++d2)
          for (int d1 = -1; d1 <= 1; ++d1)
            for (int d0 = -1; d0 <= 1; ++d0) {
              const int c0 = b0 + d0, c1 = b1 + d1, c2 = b2 + d2;
              if (c0 < 0 || c1 < 0 || c2 < 0 || c0 >= kBins || c1 >= kBins || c2 >= kBins) continue;
              const double w = (d0 == 0 ? 2 : 1) * (d1 == 0 ? 2 : 1) * (d2 == 0 ? 2 : 1);
              s += w * counts_[static_cast<std::size_t>(c0 + kBins * (c1 + kBins * c2))];
            }
        smooth_[static_cast<std::size_t>(b0 + kBins * (b1 + kBins * b2))] = s;
      }
  cut_ = *std::max_element(smooth_.begin(), smooth_.end()) * min_probability;
}

}  // namespace detail

using detail::BackgroundDifference;
using detail::ColourDensity;
using detail::ObjectRegionMask;

SilhouetteMethod ResolveSilhouetteMethod(const std::vector<CalibratedView>& views, SilhouetteMethod m) {
  if (m != SilhouetteMethod::kAuto) return m;
  const bool masks = !views.empty() && std::all_of(views.begin(), views.end(), [](auto& v) { return !v.mask.empty(); });
  if (masks) return SilhouetteMethod::kGiven;
  const bool bgs =
      !views.empty() && std::all_of(views.begin(), views.end(), [](auto& v) { return !v.background.empty(); });
  return bgs ? SilhouetteMethod::kBackground : SilhouetteMethod::kPredicted;
}

cv::Mat MiddleburySilhouette(const cv::Mat& bgr, double threshold, int dilate_px, int erode_px) {
  cv::Mat mask(bgr.size(), CV_8UC1);
  // Matlab's rgb2gray weights, then im2bw's "greater than level".
  const double t = threshold * 255.0;
  for (int y = 0; y < bgr.rows; ++y) {
    const auto* p = bgr.ptr<cv::Vec3b>(y);
    auto* m = mask.ptr<uint8_t>(y);
    for (int x = 0; x < bgr.cols; ++x) {
      const double g = 0.2989 * p[x][2] + 0.5870 * p[x][1] + 0.1140 * p[x][0];
      m[x] = g > t ? 255 : 0;
    }
  }
  if (dilate_px > 0) cv::dilate(mask, mask, Disc(dilate_px));
  if (erode_px > 0) cv::erode(mask, mask, Disc(erode_px));
  return mask;
}

void CleanMask(cv::Mat& mask, const SilhouetteOptions& o) {
  if (o.open_px > 0) cv::morphologyEx(mask, mask, cv::MORPH_OPEN, Disc(o.open_px));
  if (o.close_px > 0) cv::morphologyEx(mask, mask, cv::MORPH_CLOSE, Disc(o.close_px));
  cv::Mat labels, stats, centroids;
  if (o.min_blob_px > 0) {
    const int n = cv::connectedComponentsWithStats(mask, labels, stats, centroids, 8, CV_32S);
    std::vector<uint8_t> keep(static_cast<std::size_t>(n), 1);
    for (int i = 1; i < n; ++i) keep[static_cast<std::size_t>(i)] = stats.at<int>(i, cv::CC_STAT_AREA) >= o.min_blob_px;
    for (int y = 0; y < mask.rows; ++y) {
      auto* m = mask.ptr<uint8_t>(y);
      const int* l = labels.ptr<int>(y);
      for (int x = 0; x < mask.cols; ++x)
        if (m[x] && !keep[static_cast<std::size_t>(l[x])]) m[x] = 0;
    }
  }
  if (o.max_hole_px > 0) FillSmallHoles(mask, o.max_hole_px);
}

cv::Mat FillSmallHoles(cv::Mat& mask, int max_hole_px) {
  cv::Mat filled(mask.size(), CV_8UC1, cv::Scalar(0));
  if (max_hole_px <= 0) return filled;
  cv::Mat labels, stats, centroids;
  const cv::Mat inv = mask == 0;
  const int n = cv::connectedComponentsWithStats(inv, labels, stats, centroids, 4, CV_32S);
  std::vector<uint8_t> fill(static_cast<std::size_t>(n), 0);
  for (int i = 1; i < n; ++i) {
    const int x0 = stats.at<int>(i, cv::CC_STAT_LEFT), y0 = stats.at<int>(i, cv::CC_STAT_TOP);
    const int w = stats.at<int>(i, cv::CC_STAT_WIDTH), h = stats.at<int>(i, cv::CC_STAT_HEIGHT);
    const bool border = x0 == 0 || y0 == 0 || x0 + w == mask.cols || y0 + h == mask.rows;
    fill[static_cast<std::size_t>(i)] = !border && stats.at<int>(i, cv::CC_STAT_AREA) < max_hole_px;
  }
  for (int y = 0; y < mask.rows; ++y) {
    auto* m = mask.ptr<uint8_t>(y);
    auto* f = filled.ptr<uint8_t>(y);
    const int* l = labels.ptr<int>(y);
    for (int x = 0; x < mask.cols; ++x)
      if (!m[x] && fill[static_cast<std::size_t>(l[x])]) m[x] = f[x] = 255;
  }
  return filled;
}

cv::Mat ComputeSilhouette(const CalibratedView& view, const SilhouetteOptions& o) {
  switch (o.method) {
    case SilhouetteMethod::kGiven:
      if (view.mask.empty()) throw InputError("view '" + view.name + "': silhouette method 'given' but the view has no mask");
      return view.mask > 0;
    case SilhouetteMethod::kBackground: {
      if (view.background.empty())
        throw InputError("view '" + view.name +
                         "': silhouette method 'background' needs the empty-turntable image of this pose "
                         "(scan with a background pass, or use --silhouette predicted)");
      cv::Mat m = BackgroundDifference(view.image, view.background, ObjectRegionMask(view, o), o);
      CleanMask(m, o);
      return m;
    }
    case SilhouetteMethod::kDarkThreshold: {
      // The data set's recipe, then the documented hole rule (a hole in one mask drills a tunnel).
      cv::Mat m = MiddleburySilhouette(view.image, o.dark_threshold, o.dark_dilate_px, o.dark_erode_px);
      SilhouetteOptions holes = o;
      holes.open_px = holes.close_px = holes.min_blob_px = 0;
      CleanMask(m, holes);
      return m;
    }
    case SilhouetteMethod::kColourModel:
    case SilhouetteMethod::kPredicted:
      return ComputeSilhouettes({view}, o, 1).front();
    case SilhouetteMethod::kAuto: {
      SilhouetteOptions r = o;
      r.method = ResolveSilhouetteMethod({view}, o.method);
      return ComputeSilhouette(view, r);
    }
  }
  return {};
}

std::vector<cv::Mat> ComputeSilhouettes(const std::vector<CalibratedView>& views, const SilhouetteOptions& options,
                                        int threads) {
  SilhouetteOptions o = options;
  o.Check();
  o.method = ResolveSilhouetteMethod(views, o.method);
  std::vector<cv::Mat> masks(views.size());
  const int n = static_cast<int>(views.size());
  if (o.method == SilhouetteMethod::kPredicted) return detail::PredictedBackgroundSilhouettes(views, o, threads);
  if (o.method != SilhouetteMethod::kColourModel) {
    ParallelFor(threads, n, [&](int i) { masks[static_cast<std::size_t>(i)] = ComputeSilhouette(views[static_cast<std::size_t>(i)], o); });
    return masks;
  }
  // Colour model: a histogram of the colours of pixels the object cannot cover, pooled over the
  // views, with darker copies (shadows on the plate) added; a pixel inside the region whose colour
  // is rare in that model is object.
  std::vector<cv::Mat> regions(views.size());
  std::vector<ColourDensity> hists(views.size());
  ParallelFor(threads, n, [&](int i) {
    const auto& v = views[static_cast<std::size_t>(i)];
    regions[static_cast<std::size_t>(i)] = ObjectRegionMask(v, o);
    auto& h = hists[static_cast<std::size_t>(i)];
    for (int y = 0; y < v.image.rows; y += 2) {
      const auto* p = v.image.ptr<cv::Vec3b>(y);
      const auto* r = regions[static_cast<std::size_t>(i)].ptr<uint8_t>(y);
      for (int x = 0; x < v.image.cols; x += 2) {
        if (r[x]) continue;
        for (const float s : {1.0f, 0.8f, 0.6f, 0.45f, 0.3f}) {
          const cv::Vec3b c(static_cast<uint8_t>(p[x][0] * s), static_cast<uint8_t>(p[x][1] * s),
                            static_cast<uint8_t>(p[x][2] * s));
          h.Add(c, s == 1.0f ? 1.0 : 0.5);
        }
      }
    }
  });
  ColourDensity model;
  for (const auto& h : hists) model.Add(h);
  model.Finish(o.colour_model_min_probability);
  ParallelFor(threads, n, [&](int i) {
    const auto& v = views[static_cast<std::size_t>(i)];
    cv::Mat m(v.image.size(), CV_8UC1, cv::Scalar(0));
    for (int y = 0; y < v.image.rows; ++y) {
      const auto* p = v.image.ptr<cv::Vec3b>(y);
      const auto* r = regions[static_cast<std::size_t>(i)].ptr<uint8_t>(y);
      auto* mm = m.ptr<uint8_t>(y);
      for (int x = 0; x < v.image.cols; ++x)
        if (r[x] && !model.Common(p[x])) mm[x] = 255;
    }
    // The classification leaves specks of dark glaze inside the object; an opening would widen them
    // into holes and eat thin parts (the handle), so the colour model's masks get no opening (the
    // closing and the blob and hole rules still apply). Object pixels the model cannot place (a board
    // standing on the plate, seen at a grazing angle) form separate blobs much smaller than the
    // object: blobs under kMinorBlobFraction of the largest are dropped.
    constexpr double kMinorBlobFraction = 0.2;
    SilhouetteOptions co = o;
    co.open_px = 0;
    CleanMask(m, co);
    cv::Mat labels, stats, centroids;
    const int blobs = cv::connectedComponentsWithStats(m, labels, stats, centroids, 8, CV_32S);
    int largest = 0;
    for (int k = 1; k < blobs; ++k) largest = std::max(largest, stats.at<int>(k, cv::CC_STAT_AREA));
    std::vector<uint8_t> keep(static_cast<std::size_t>(std::max(blobs, 1)), 0);
    for (int k = 1; k < blobs; ++k)
      keep[static_cast<std::size_t>(k)] = stats.at<int>(k, cv::CC_STAT_AREA) >= kMinorBlobFraction * largest;
    for (int y = 0; y < m.rows; ++y) {
      auto* mm = m.ptr<uint8_t>(y);
      const int* l = labels.ptr<int>(y);
      for (int x = 0; x < m.cols; ++x)
        if (mm[x] && !keep[static_cast<std::size_t>(l[x])]) mm[x] = 0;
    }
    masks[static_cast<std::size_t>(i)] = m;
  });
  return masks;
}

double MaskIoU(const cv::Mat& a, const cv::Mat& b) {
  CV_Assert(a.size() == b.size() && a.type() == CV_8UC1 && b.type() == CV_8UC1);
  std::size_t inter = 0, uni = 0;
  for (int y = 0; y < a.rows; ++y) {
    const auto* pa = a.ptr<uint8_t>(y);
    const auto* pb = b.ptr<uint8_t>(y);
    for (int x = 0; x < a.cols; ++x) {
      const bool u = pa[x] != 0, v = pb[x] != 0;
      inter += u && v;
      uni += u || v;
    }
  }
  return uni == 0 ? 1.0 : static_cast<double>(inter) / static_cast<double>(uni);
}

cv::Mat RegionMask(const CalibratedView& view, const Eigen::AlignedBox3d& box, int margin_px) {
  const int w = view.camera.width_px, h = view.camera.height_px;
  cv::Mat all(h, w, CV_8UC1, cv::Scalar(255));
  if (box.isEmpty()) return all;
  const Eigen::Isometry3d camera_from_table = view.table_from_camera.inverse();
  std::vector<cv::Point2f> pts;
  constexpr int kPerEdge = 16;  // distortion bends the box's edges: sample them
  for (int e = 0; e < 12; ++e) {
    const int axis = e / 4, other = e % 4;
    for (int k = 0; k <= kPerEdge; ++k) {
      Eigen::Vector3d p;
      const double t = static_cast<double>(k) / kPerEdge;
      const int a1 = (axis + 1) % 3, a2 = (axis + 2) % 3;
      p(axis) = box.min()(axis) + t * box.sizes()(axis);
      p(a1) = other & 1 ? box.max()(a1) : box.min()(a1);
      p(a2) = other & 2 ? box.max()(a2) : box.min()(a2);
      const auto px = view.camera.Project(camera_from_table * p);
      if (!px) return all;
      pts.emplace_back(static_cast<float>(px->x()), static_cast<float>(px->y()));
    }
  }
  std::vector<cv::Point2f> hull_f;
  cv::convexHull(pts, hull_f);
  // Pixel centres at integer coordinates (OpenCV's convention): fill at 1/16 pixel precision.
  std::vector<cv::Point> hull;
  for (const auto& q : hull_f) hull.emplace_back(cvRound(q.x * 16), cvRound(q.y * 16));
  cv::Mat m(h, w, CV_8UC1, cv::Scalar(0));
  cv::fillConvexPoly(m, hull, cv::Scalar(255), cv::LINE_8, 4);
  if (margin_px > 0)
    cv::dilate(m, m, cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(2 * margin_px + 1, 2 * margin_px + 1)));
  return m;
}

}  // namespace ngarig::planner
