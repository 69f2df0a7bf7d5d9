# Test doubles (issue #17: kept out of the production libraries): FakeStage, an in-process rotary stage
# on an injectable clock (acquisition's scan tests), and SyntheticScene, analytic shapes rendered into
# calibrated views with their truth (the reconstruction and NGA tests). Only tests link this library.
add_library(ngarig_test_doubles STATIC src/fake_stage.cc src/synthetic_scene.cc)
target_include_directories(ngarig_test_doubles PUBLIC include)
target_link_libraries(ngarig_test_doubles
  PUBLIC ngarig_acquisition ngarig_reconstruction
  PRIVATE ngarig_build_flags fmt::fmt TBB::tbb opencv_imgproc)
