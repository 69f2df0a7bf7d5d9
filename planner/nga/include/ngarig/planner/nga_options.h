#pragma once
// Options of the Natural Grasping Axis planner (paper section 2). Lengths in metres.
#include <stdexcept>
#include <string>

namespace ngarig::planner {

class NgaInputError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

struct NgaOptions {
  double parallelism_deg = 15.0;   // mega-surface growth: max angle to the region's mean normal
  double pad_area_m2 = 0.02 * 0.02;  // mega-surface cap: one finger pad, about 20 mm x 20 mm
  double friction = 0.5;           // Coulomb friction mu; alpha_max = atan(mu) by default
  double max_opening_m = 0.25;     // d_max, the gripper's maximum opening
  int axes = 6;                    // K, size of the ranked panel
  double reducing_coefficient = 0.1;  // influence multiplier of couples that produced an axis

  void Check() const;
};

}  // namespace ngarig::planner
