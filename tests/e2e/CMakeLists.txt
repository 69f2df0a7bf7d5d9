# End-to-end tests of `ngarig run` (label e2e): the whole pipeline on the simulated rig.
ngarig_add_gtest(e2e_sim_run_test MODULE e2e LABELS e2e TIMEOUT 900
  SOURCES sim_run_test.cc
  LINKS ngarig_app ngarig_acquisition ngarig_sim nlohmann_json::nlohmann_json)
# The same over a vcan with `ngarig sim drive` and `ngarig sim gripper` as separate processes
# (labels vcan and e2e: tests/vcan/run-vcan-suite runs it).
ngarig_add_gtest(e2e_vcan_run_test MODULE vcan LABELS vcan e2e TIMEOUT 900
  SOURCES vcan_run_test.cc
  LINKS ngarig_app ngarig_acquisition ngarig_firmware_iface nlohmann_json::nlohmann_json)
target_compile_definitions(e2e_vcan_run_test PRIVATE NGARIG_BIN="$<TARGET_FILE:ngarig>")
add_dependencies(e2e_vcan_run_test ngarig)
# Recorded frames: the committed session in tests/data/recorded_teapot replayed by `ngarig run --from`.
ngarig_add_gtest(e2e_recorded_run_test MODULE e2e LABELS e2e TIMEOUT 600
  SOURCES recorded_run_test.cc
  LINKS ngarig_app nlohmann_json::nlohmann_json)
