# End-to-end tests of `ngarig run` (label e2e): the whole pipeline on the simulated rig.
ngarig_add_gtest(e2e_sim_run_test MODULE e2e LABELS e2e TIMEOUT 900
  SOURCES sim_run_test.cc
  LINKS ngarig_app ngarig_acquisition ngarig_sim nlohmann_json::nlohmann_json)
# The whole run over a vcan with the drive and the gripper as separate processes is the reference run
# of tests/vcan/v4l2loopback_run_test.py (label vcan), which holds the gripper's stored panel too.
# Recorded frames: the committed session in tests/data/recorded_teapot replayed by `ngarig run --from`.
ngarig_add_gtest(e2e_recorded_run_test MODULE e2e LABELS e2e TIMEOUT 600
  SOURCES recorded_run_test.cc
  LINKS ngarig_app nlohmann_json::nlohmann_json)
