# ngarig_sim: the simulated rig — virtual CAN bus, CiA 402 drive, rendered camera, gripper controller.
ngarig_module(ngarig_sim
  SOURCES
    src/virtual_bus.cc
  PUBLIC_LINKS
    ngarig_firmware_iface
    ngarig_acquisition
    ngarig_calib
  PRIVATE_LINKS
    spdlog::spdlog)
