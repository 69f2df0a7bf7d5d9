# Simulated drive benchmarks. Run: build/release/bench/sim/ngarig_bench_sim_drive
add_executable(ngarig_bench_sim_drive sim_drive_bench.cc)
target_link_libraries(ngarig_bench_sim_drive PRIVATE ngarig_sim benchmark::benchmark ngarig_build_flags)
# Renderer benchmarks (issue #4). Run: build/release/bench/sim/ngarig_bench_render
add_executable(ngarig_bench_render render_bench.cc)
target_link_libraries(ngarig_bench_render PRIVATE ngarig_sim benchmark::benchmark ngarig_build_flags)
# Panel export to the simulated gripper controller (issue #8). Run: build/release/bench/sim/ngarig_bench_gripper_export
add_executable(ngarig_bench_gripper_export gripper_export_bench.cc)
target_link_libraries(ngarig_bench_gripper_export PRIVATE ngarig_sim benchmark::benchmark ngarig_build_flags)
