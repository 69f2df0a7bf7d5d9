# Tests that need a real SocketCAN interface (a vcan). They carry the label "vcan": the main
# test run (`ctest -LE vcan`, the release/ci/asan test presets) leaves them out, and
# tests/vcan/run-vcan-suite runs them (`ctest -L vcan`) either natively, when this kernel can
# create a vcan interface, or inside a throwaway QEMU VM with a Debian kernel that has CAN
# (see docs/vcan.md). The interface is named by NGARIG_VCAN_IFACE (default vcan0).
ngarig_add_gtest(vcan_raw_socket_test MODULE vcan LABELS vcan SOURCES raw_socket_test.cc)
ngarig_add_gtest(vcan_socketcan_bus_test MODULE vcan LABELS vcan SOURCES socketcan_bus_test.cc LINKS ngarig_firmware_iface)
