#include <gtest/gtest.h>

#include "ngarig/planner/nga_options.h"
#include "ngarig/planner/reconstruction_options.h"

namespace ngarig::planner {
namespace {

TEST(PlannerOptions, DefaultsPass) {
  EXPECT_NO_THROW(ReconstructionOptions{}.Check());
  EXPECT_NO_THROW(NgaOptions{}.Check());
  EXPECT_DOUBLE_EQ(ReconstructionOptions{}.voxel_mm, 2.0);
  EXPECT_DOUBLE_EQ(NgaOptions{}.friction, 0.5);
}

TEST(PlannerOptions, OpeningInMillimetresIsCaughtWithAHint) {
  NgaOptions o;
  o.max_opening_m = 250;  // someone passed millimetres
  try {
    o.Check();
    FAIL();
  } catch (const NgaInputError& e) {
    EXPECT_NE(std::string(e.what()).find("mm?"), std::string::npos);
  }
}

TEST(PlannerOptions, BadVoxelSizeIsRejected) {
  ReconstructionOptions o;
  o.voxel_mm = 0;
  EXPECT_THROW(o.Check(), InputError);
  o.voxel_mm = 2;
  o.threshold = -1;
  EXPECT_THROW(o.Check(), InputError);
}

}  // namespace
}  // namespace ngarig::planner
