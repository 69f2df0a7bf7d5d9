#pragma once
// Importer for the Middlebury multi-view stereo "par" files (Seitz et al., CVPR 2006; e.g.
// dinoSparseRing/dinoSR_par.txt): the first line is the number of images, then one line per image
//   imgname.png k11 k12 k13 k21 k22 k23 k31 k32 k33 r11 r12 r13 r21 r22 r23 r31 r32 r33 t1 t2 t3
// with P = K [R | t] mapping world points (metres) to pixels: x_cam = R x_world + t.
// The views come back with table_from_camera = world_from_camera (the data set's frame is not a
// turntable frame: reconstruct with ground_plane = false). K must have zero skew.
// Pixel convention: the data set says "image origin top-left"; ngarig takes K as given in OpenCV's
// convention ((0, 0) = centre of the top-left pixel); `pixel_offset_px` is added to cx, cy otherwise.
#include <Eigen/Geometry>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "ngarig/planner/calibrated_view.h"

namespace ngarig::planner {

struct MiddleburyOptions {
  bool load_images = true;      // read each image (next to the par file); false: cameras only
  double pixel_offset_px = 0.0; // added to cx and cy (e.g. -1 for a 1-based K), pixels
};

// Parses par text; `name` is used in messages. Images are not loaded (image stays empty); each view's
// `source` is the image file named on its line, `name` that name without extension, and the camera
// size 640 x 480 (the data sets' size; LoadMiddlebury takes it from the image).
// Throws InputError naming the line and the field.
std::vector<CalibratedView> ParseMiddleburyPar(const std::string& text, const std::string& name = "<par>",
                                               const MiddleburyOptions& options = {});
// Reads a par file and (by default) the images beside it. Throws InputError.
std::vector<CalibratedView> LoadMiddlebury(const std::filesystem::path& par_file,
                                           const MiddleburyOptions& options = {});

// The object's bounding box the data sets' README.txt gives ("The (tight) bounding box for the ...
// model is\n(x0 y0 z0)\n(x1 y1 z1)", metres, world frame); nullopt when the text has none.
std::optional<Eigen::AlignedBox3d> ParseMiddleburyBoundingBox(const std::string& readme_text);
// The same from README.txt beside the par file; nullopt when there is no such file or box.
std::optional<Eigen::AlignedBox3d> ReadMiddleburyBoundingBox(const std::filesystem::path& par_file);

// What `ngarig reconstruct --middlebury` reconstructs (shared with the reconstruction suite): the views
// of the par file, only those the data set's `*good_silhouette_images*` list names unless all_views, and
// the README's bounding box padded by pad_m as the region (when use_readme_box and it has one).
// Throws InputError naming the file when the par file is missing, is a folder, or cannot be read.
struct MiddleburySet {
  std::vector<CalibratedView> views;
  std::optional<Eigen::AlignedBox3d> region;  // padded
  std::string good_list;                      // the list file used (empty: none, or all_views)
  std::vector<std::string> left_out;          // views not in that list
};
MiddleburySet LoadMiddleburySet(const std::filesystem::path& par_file, bool all_views = false,
                                bool use_readme_box = true, double pad_m = 0.003);

}  // namespace ngarig::planner
