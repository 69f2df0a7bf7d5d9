# ngarig_calib: camera model, board layouts, AprilTag detection, intrinsics/pose/axis calibration.
# apriltag and Ceres are PRIVATE: no public header includes them.
ngarig_module(ngarig_calib
  SOURCES
    src/camera.cc
    src/board.cc
    src/board_io.cc
    src/board_draw.cc
    src/detect.cc
    src/calibrate.cc
    src/calib_output.cc
    src/calibrate_frames.cc
    src/option_table.cc
  PUBLIC_LINKS
    ngarig_util  # ngarig/util/input_error.h in public headers
    Eigen3::Eigen
    opencv_core
  PRIVATE_LINKS
    spdlog::spdlog
    TBB::tbb
    apriltag::apriltag
    opencv_imgproc
    opencv_imgcodecs
    nlohmann_json::nlohmann_json
    yaml-cpp
    opencv_calib3d
    Ceres::ceres)
