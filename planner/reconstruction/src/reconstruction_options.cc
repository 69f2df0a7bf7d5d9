#include "ngarig/planner/reconstruction_options.h"

#include <cmath>

namespace ngarig::planner {

void ReconstructionOptions::Check() const {
  auto bad = [](const std::string& what) { throw InputError("reconstruction options: " + what); };
  if (!(voxel_mm >= 0.1 && voxel_mm <= 100)) bad("voxel_mm must be in [0.1, 100] mm, got " + std::to_string(voxel_mm));
  if (coarse_levels < 0 || coarse_levels > 8) bad("coarse_levels must be in 0..8");
  if (!(threshold > 0) || !std::isfinite(threshold)) bad("threshold must be a positive number");
  if (min_views < 1) bad("min_views must be at least 1");
}

}  // namespace ngarig::planner
