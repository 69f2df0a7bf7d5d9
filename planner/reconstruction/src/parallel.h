#pragma once
// The reconstruction's parallel loops are util's (ngarig/util/parallel.h).
#include "ngarig/util/parallel.h"

namespace ngarig::planner {
using util::ParallelFor;
using util::ParallelRange;
}  // namespace ngarig::planner
