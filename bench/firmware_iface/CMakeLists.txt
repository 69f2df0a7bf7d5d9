# CAN transport benchmarks: frame round trip on the virtual bus and, where the interface exists
# (the vcan VM), on a vcan through SocketCanBus. Run: build/release/bench/firmware_iface/ngarig_bench_can_transport
add_executable(ngarig_bench_can_transport can_transport_bench.cc)
target_link_libraries(ngarig_bench_can_transport PRIVATE ngarig_firmware_iface ngarig_sim benchmark::benchmark ngarig_build_flags)

# CANopen master / turntable benchmarks against the sim drive on the virtual bus (SDO round trip,
# controller overhead per scan step). Run: build/release/bench/firmware_iface/ngarig_bench_turntable
add_executable(ngarig_bench_turntable turntable_bench.cc)
target_link_libraries(ngarig_bench_turntable PRIVATE ngarig_firmware_iface ngarig_sim benchmark::benchmark spdlog::spdlog ngarig_build_flags)
