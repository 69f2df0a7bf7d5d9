# Planner benchmarks: NgaPlanner::Plan on analytic meshes and the teapot at 5k / 20k / 80k triangles.
# Run: build/release/bench/nga/ngarig_bench_nga
add_executable(ngarig_bench_nga nga_bench.cc)
target_link_libraries(ngarig_bench_nga PRIVATE ngarig_nga ngarig_sim benchmark::benchmark ngarig_build_flags)
target_compile_definitions(ngarig_bench_nga PRIVATE NGARIG_NGA_BENCH_DATA="${PROJECT_SOURCE_DIR}/tests/data")
