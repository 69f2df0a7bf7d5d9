ngarig_add_gtest(firmware_iface_can_frame_test MODULE firmware_iface LABELS unit
  SOURCES can_frame_test.cc
  LINKS ngarig_firmware_iface)
ngarig_add_gtest(firmware_iface_socketcan_bus_test MODULE firmware_iface LABELS unit
  SOURCES socketcan_bus_test.cc
  LINKS ngarig_firmware_iface)
ngarig_add_gtest(firmware_iface_candump_log_test MODULE firmware_iface LABELS unit
  SOURCES candump_log_test.cc
  LINKS ngarig_firmware_iface)
# CANopen master and CiA 402 drive master, frame by frame against scripted peers.
ngarig_add_gtest(firmware_iface_canopen_test MODULE firmware_iface LABELS unit
  SOURCES canopen_test.cc sdo_client_test.cc cia402_test.cc
  LINKS ngarig_firmware_iface)
# The turntable contract against the simulated drive on the virtual bus (ManualClock: instant).
ngarig_add_gtest(firmware_iface_turntable_sim_test MODULE firmware_iface LABELS integration
  SOURCES turntable_sim_test.cc
  LINKS ngarig_firmware_iface ngarig_sim)
# The same contract over a vcan against `ngarig sim drive` as a separate process (label vcan:
# tests/vcan/run-vcan-suite runs it; skipped without the interface).
ngarig_add_gtest(firmware_iface_turntable_vcan_test MODULE vcan LABELS vcan TIMEOUT 600
  SOURCES turntable_vcan_test.cc
  LINKS ngarig_firmware_iface ngarig_sim)
target_compile_definitions(firmware_iface_turntable_vcan_test PRIVATE NGARIG_BIN="$<TARGET_FILE:ngarig>")
add_dependencies(firmware_iface_turntable_vcan_test ngarig)
# The gripper protocol (issue #8/#9): checksums, ids, gripper.dbc against the encoder, the sender's timeouts.
ngarig_add_gtest(firmware_iface_gripper_export_test MODULE firmware_iface LABELS unit
  SOURCES gripper_export_test.cc
  LINKS ngarig_firmware_iface nlohmann_json::nlohmann_json)
target_compile_definitions(firmware_iface_gripper_export_test PRIVATE
  NGARIG_GRIPPER_DBC="${PROJECT_SOURCE_DIR}/firmware_iface/gripper.dbc")
# The same frames judged by an independent CAN stack: `ngarig export --candump` decoded by canmatrix
# through gripper.dbc, every value against axes.json, both checksums recomputed in Python.
ngarig_add_script_test(firmware_iface/gripper_frames_decoded_by_canmatrix_match_axes_json LABELS unit TIMEOUT 120
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/gripper_dbc_canmatrix_check.py $<TARGET_FILE:ngarig>
          ${PROJECT_SOURCE_DIR}/firmware_iface/gripper.dbc ${CMAKE_CURRENT_BINARY_DIR}/gripper_canmatrix_work)
# The panel export between processes over a vcan: `ngarig export` -> `ngarig sim gripper --store`
# (label vcan: tests/vcan/run-vcan-suite runs it; skipped without the interface).
ngarig_add_gtest(firmware_iface_gripper_vcan_test MODULE vcan LABELS vcan TIMEOUT 600
  SOURCES gripper_vcan_test.cc
  LINKS ngarig_nga nlohmann_json::nlohmann_json)
target_compile_definitions(firmware_iface_gripper_vcan_test PRIVATE NGARIG_BIN="$<TARGET_FILE:ngarig>")
add_dependencies(firmware_iface_gripper_vcan_test ngarig)
# `ngarig canlog decode`: CiA 301/402 reading of a candump log (issue #22).
ngarig_add_gtest(firmware_iface_canopen_decode_test MODULE firmware_iface LABELS unit
  SOURCES canopen_decode_test.cc
  LINKS ngarig_firmware_iface)

# The in-process virtual bus (firmware_iface/virtual_bus.h): delivery, filters, fault injection, and the
# CanBus contract (issue #17: it moved here from sim, below everything that uses it).
ngarig_add_gtest(firmware_iface_virtual_bus_test MODULE firmware_iface LABELS unit
  SOURCES virtual_bus_test.cc
  LINKS ngarig_firmware_iface)
ngarig_add_gtest(firmware_iface_virtual_bus_faults_test MODULE firmware_iface LABELS unit
  SOURCES virtual_bus_faults_test.cc
  LINKS ngarig_firmware_iface)
ngarig_add_gtest(firmware_iface_virtual_bus_contract_test MODULE firmware_iface LABELS unit
  SOURCES virtual_bus_contract_test.cc
  LINKS ngarig_firmware_iface)
