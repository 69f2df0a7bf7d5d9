# Reconstruction benchmarks (Google Benchmark) on the paper's workload: the simulated rig's 20 views
# of the teapot (640 x 480), 2 mm voxels over the teapot's box (~1.6 M voxels). Run:
#   build/release/bench/reconstruction/ngarig_bench_reconstruction
# (the views are rendered once at start-up, ~20 s on 2 cores; docs/reconstruction.md lists the figures)
add_executable(ngarig_bench_reconstruction reconstruction_bench.cc)
target_link_libraries(ngarig_bench_reconstruction PRIVATE ngarig_reconstruction ngarig_sim benchmark::benchmark
  spdlog::spdlog ngarig_build_flags)
