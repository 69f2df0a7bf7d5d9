#pragma once
// Silhouettes (object masks) of calibrated views: background difference with shadow rejection, the
// Middlebury dark-background recipe, or a colour model of plate and background learnt from pixels
// that the object cannot cover (known geometry); then morphological clean-up. Masks are CV_8UC1,
// 255 = object, 0 = background, in the views' original (distorted) image geometry.
#include <opencv2/core.hpp>
#include <vector>

#include "ngarig/planner/calibrated_view.h"
#include "ngarig/planner/reconstruction_options.h"

namespace ngarig::planner {

// The method kAuto resolves to for these views.
SilhouetteMethod ResolveSilhouetteMethod(const std::vector<CalibratedView>& views, SilhouetteMethod m);

// One view's silhouette. kColourModel needs every view (the model is learnt over all of them): use
// ComputeSilhouettes. Throws InputError when the method's input is missing (no background image, no mask).
cv::Mat ComputeSilhouette(const CalibratedView& view, const SilhouetteOptions& options);
// Every view's silhouette (in parallel).
std::vector<cv::Mat> ComputeSilhouettes(const std::vector<CalibratedView>& views, const SilhouetteOptions& options,
                                        int threads = 0);

// The Middlebury recipe on its own (threshold, dilate, erode), as the data set's README describes.
cv::Mat MiddleburySilhouette(const cv::Mat& bgr, double threshold = 0.19, int dilate_px = 10, int erode_px = 7);

// Clean-up: opening, closing, small blobs dropped, small holes filled (SilhouetteOptions fields).
void CleanMask(cv::Mat& mask, const SilhouetteOptions& options);
// Fills the mask's holes (4-connected background regions not touching the image border) smaller
// than max_hole_px pixels; returns the pixels it filled (CV_8UC1, 255). Nothing when max_hole_px <= 0.
cv::Mat FillSmallHoles(cv::Mat& mask, int max_hole_px);

// The pixels whose rays can meet the box (table/world frame, metres) in this view: the convex hull of
// the box's edges projected (distortion included), widened by margin_px. CV_8UC1, 255 inside. All
// pixels when part of the box lies behind the camera (nothing can be ruled out then).
cv::Mat RegionMask(const CalibratedView& view, const Eigen::AlignedBox3d& box, int margin_px = 3);

// Intersection over union of two masks (nonzero = object); 1 when both are empty.
double MaskIoU(const cv::Mat& a, const cv::Mat& b);

}  // namespace ngarig::planner
