# ngarig_firmware_iface: CAN transport (SocketCAN), CANopen master, CiA 402 drive, turntable.
# libsocketcan is a PRIVATE dependency: no public header includes it.
ngarig_module(ngarig_firmware_iface
  SOURCES
    src/can_frame.cc
    src/can_bus.cc
  PUBLIC_LINKS
    Threads::Threads
  PRIVATE_LINKS
    spdlog::spdlog
    PkgConfig::SOCKETCAN)
