# ngarig_firmware_iface: CAN transport (SocketCAN), CANopen master, CiA 402 drive, turntable.
# libsocketcan is a PRIVATE dependency: no public header includes it.
ngarig_module(ngarig_firmware_iface
  SOURCES
    src/can_frame.cc
    src/can_bus.cc
    src/socketcan_bus.cc
    src/candump_log.cc
    src/canopen.cc
    src/canopen_error.cc
    src/canopen_decode.cc
    src/sdo_client.cc
    src/pdo.cc
    src/cia402.cc
    src/turntable.cc
    src/turntable_option_table.cc
    src/gripper_protocol.cc
    src/gripper_export.cc
    src/virtual_bus.cc
    src/open_can_bus.cc
  PUBLIC_LINKS
    ngarig_util  # ngarig/util/input_error.h in public headers
    Threads::Threads
  PRIVATE_LINKS
    spdlog::spdlog
    fmt::fmt
    nlohmann_json::nlohmann_json
    PkgConfig::SOCKETCAN)

