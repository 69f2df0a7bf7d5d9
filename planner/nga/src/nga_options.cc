#include "ngarig/planner/nga_options.h"

#include <cmath>

namespace ngarig::planner {

void NgaOptions::Check() const {
  auto bad = [](const std::string& what) { throw NgaInputError("planner options: " + what); };
  if (!(parallelism_deg > 0 && parallelism_deg < 90)) bad("parallelism_deg must be in (0, 90)");
  if (!(pad_area_m2 > 0 && pad_area_m2 < 1)) bad("pad_area_m2 must be in (0, 1) m^2");
  if (!(friction > 0 && friction <= 2)) bad("friction must be in (0, 2], got " + std::to_string(friction));
  if (!(max_opening_m > 0 && max_opening_m <= 2))
    bad("max_opening_m must be in (0, 2] m, got " + std::to_string(max_opening_m) + " (is the unit mm?)");
  if (axes < 1 || axes > 100) bad("axes must be in 1..100");
  if (!(reducing_coefficient >= 0 && reducing_coefficient < 1)) bad("reducing_coefficient must be in [0, 1)");
}

}  // namespace ngarig::planner
