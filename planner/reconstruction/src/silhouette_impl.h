#pragma once
// Internal: the silhouette building blocks shared by silhouette.cc and predicted_background.cc.
#include <opencv2/core.hpp>
#include <vector>

#include "ngarig/planner/calibrated_view.h"
#include "ngarig/planner/reconstruction_options.h"

namespace ngarig::planner::detail {

// The background difference against a background image (see silhouette.cc). The noise and the
// per-channel gain are measured on the pixels where `measured_outside` is 0.
cv::Mat BackgroundDifference(const cv::Mat& img, const cv::Mat& bg, const cv::Mat& measured_outside,
                             const SilhouetteOptions& o);

// The pixels the object's region (a cylinder of SilhouetteOptions::region_radius_m and
// region_height_m about the table's z axis) can cover in this view: CV_8UC1, 255 inside.
cv::Mat ObjectRegionMask(const CalibratedView& view, const SilhouetteOptions& o);

// A colour histogram (levels_per_bin levels per channel: 16 or 8) and its density test: a colour is
// common when its smoothed count reaches `min_fraction` of the densest bin's.
class ColourDensity {
 public:
  explicit ColourDensity(int levels_per_bin = 16);
  int Bin(const cv::Vec3b& c) const { return (c[0] >> shift_) + bins_ * ((c[1] >> shift_) + bins_ * (c[2] >> shift_)); }
  void Add(const cv::Vec3b& c, double weight = 1.0) { counts_[static_cast<std::size_t>(Bin(c))] += weight; }
  void Add(const ColourDensity& other);  // same levels_per_bin
  // Smooths (3 x 3 x 3, weights 2 on the centre axis) and fixes the cut; call once after the Adds.
  void Finish(double min_fraction);
  bool Common(const cv::Vec3b& c) const { return smooth_[static_cast<std::size_t>(Bin(c))] >= cut_; }
  bool Empty() const;

 private:
  int shift_, bins_;
  std::vector<double> counts_;
  std::vector<double> smooth_;
  double cut_ = 0;
};

// Every view's silhouette by the predicted background (SilhouetteMethod::kPredicted).
std::vector<cv::Mat> PredictedBackgroundSilhouettes(const std::vector<CalibratedView>& views,
                                                    const SilhouetteOptions& o, int threads);

}  // namespace ngarig::planner::detail
