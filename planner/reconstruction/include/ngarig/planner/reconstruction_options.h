#pragma once
// Options of the reconstruction (paper section 3: voxel colouring, coarse to fine).
#include <stdexcept>
#include <string>

namespace ngarig::planner {

class InputError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

struct ReconstructionOptions {
  double voxel_mm = 2.0;            // finest voxel edge, millimetres
  int coarse_levels = 3;            // coarse-to-fine levels above the finest (each doubles the edge)
  double threshold = 30.0;          // eq. (4): dR + dG + dB (std. dev. sum, 8-bit levels) below this is consistent
  bool adaptive_threshold = false;  // scale the threshold with the footprint's texture
  int min_views = 2;                // a voxel must be seen by at least this many views to be tested

  // Throws InputError naming the option.
  void Check() const;
};

}  // namespace ngarig::planner
