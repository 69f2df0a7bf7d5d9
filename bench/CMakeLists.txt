# The Google Benchmark programs (`ngarig bench` runs the end-to-end ones; docs/benchmarks.md), one folder a
# module, here above every module: a benchmark may link the simulator to make its input (rendered views, a
# simulated drive) without any module's own build depending on a module above it (issue #17).
# Binaries: build/<preset>/bench/<module>/ngarig_bench_*.
add_subdirectory(firmware_iface)
add_subdirectory(calib)
add_subdirectory(acquisition)
add_subdirectory(reconstruction)
add_subdirectory(nga)
add_subdirectory(sim)
