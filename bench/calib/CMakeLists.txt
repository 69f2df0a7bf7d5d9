# Calibration benchmarks: 20 rendered frames of the default rig -> full calibration (detection + joint
# refinement + cross-validation), and its parts.
# Run: build/release/bench/calib/ngarig_bench_calib
add_executable(ngarig_bench_calib calib_bench.cc)
target_link_libraries(ngarig_bench_calib PRIVATE ngarig_calib ngarig_sim benchmark::benchmark spdlog::spdlog ngarig_build_flags)
