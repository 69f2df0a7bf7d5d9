# Scan benchmarks on the simulated rig in real time (sim drive on its own thread, fw::Turntable over the
# virtual bus, the test camera at a realistic resolution, the session written to a temporary folder).
# Run: build/release/bench/acquisition/ngarig_bench_scan
add_executable(ngarig_bench_scan scan_bench.cc)
target_link_libraries(ngarig_bench_scan PRIVATE ngarig_acquisition ngarig_sim benchmark::benchmark spdlog::spdlog
  ngarig_build_flags)
