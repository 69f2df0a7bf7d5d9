ngarig_add_gtest(app_cli_test MODULE app LABELS unit
  SOURCES cli_test.cc
  LINKS ngarig_app nlohmann_json::nlohmann_json)

# The installed command itself: --help lists every subcommand of the documented interface.
ngarig_add_script_test(app/ngarig_help_lists_subcommands LABELS integration
  COMMAND ${CMAKE_COMMAND} -DNGARIG=$<TARGET_FILE:ngarig> -P ${CMAKE_CURRENT_SOURCE_DIR}/check_help.cmake)

# The drive command on the simulated drive: the scan motion without a camera.
ngarig_add_script_test(app/ngarig_drive_sim_sweep LABELS integration TIMEOUT 60
  COMMAND ${CMAKE_COMMAND} -DNGARIG=$<TARGET_FILE:ngarig> -P ${CMAKE_CURRENT_SOURCE_DIR}/check_drive_sweep.cmake)
ngarig_add_script_test(app/ngarig_drive_sigint_stops_the_motor LABELS integration TIMEOUT 60
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/drive_sigint.sh $<TARGET_FILE:ngarig>)
# Exit 3's message: "motor stopped" only when the drive confirmed it (issue #20).
ngarig_add_script_test(app/ngarig_drive_exit3_says_what_the_drive_confirmed LABELS integration TIMEOUT 120
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/drive_fault_messages.sh $<TARGET_FILE:ngarig>)

# The appliance loop of `ngarig serve` on the virtual bus (fake pipeline, ManualClock).
ngarig_add_gtest(app_appliance_test MODULE app LABELS unit
  SOURCES appliance_test.cc
  LINKS ngarig_appliance ngarig_sim ngarig_firmware_iface)

# report.html of a real (rendered) session, loaded in headless Chromium.
ngarig_add_gtest(app_report_test MODULE app LABELS integration TIMEOUT 300
  SOURCES report_test.cc
  LINKS ngarig_app opencv_imgcodecs)

# axes.json -> gripper records and `ngarig export --jsonl` (issue #8; the CAN transfer: tests/sim, tests/firmware_iface).
ngarig_add_gtest(app_export_test MODULE app LABELS unit
  SOURCES export_test.cc
  LINKS ngarig_app nlohmann_json::nlohmann_json)
target_include_directories(app_export_test PRIVATE ${PROJECT_SOURCE_DIR}/app/src)

# The calibrate stage on a rendered session with a background pass (both passes calibrated together).
# Also detections.json against docs/detections.schema.json (python3-jsonschema), `ngarig calibrate detect`,
# a camera moved between the passes and damaged frames.
ngarig_add_gtest(app_calibrate_stage_test MODULE app LABELS integration TIMEOUT 600
  SOURCES calibrate_stage_test.cc
  LINKS ngarig_app nlohmann_json::nlohmann_json opencv_imgcodecs opencv_imgproc)
target_compile_definitions(app_calibrate_stage_test PRIVATE NGARIG_SOURCE_DIR_FOR_TESTS="${PROJECT_SOURCE_DIR}")
# The self-check's degraded result end to end: reconstruct and run --from exit 4 (issue #16).
ngarig_add_gtest(app_degraded_test MODULE app LABELS integration TIMEOUT 300
  SOURCES degraded_test.cc
  LINKS ngarig_app nlohmann_json::nlohmann_json)

# The fault matrix (issue #22), one seed of every row: each a real `ngarig scan --sim` process with a
# drive, bus, camera, signal or write fault; crash, hang, stop on the wire, session, resume and lost frames
# judged (python3 on the bench's JSON). The scans wait on the simulated rig's real time (~70 s wall).
ngarig_add_script_test(app/ngarig_bench_faults_one_seed_of_every_row LABELS integration slow faults TIMEOUT 900
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/bench_faults_check.py $<TARGET_FILE:ngarig>
          ${CMAKE_CURRENT_BINARY_DIR}/bench_faults_work)
# Its 34 scans wait on real time with 150..350 ms heartbeat supervision: alone, not beside the
# reconstruction tests that take every core (CI failed there once: a resume, exit 3).
set_tests_properties(app/ngarig_bench_faults_one_seed_of_every_row PROPERTIES RUN_SERIAL TRUE)

# A pause of the whole host (SIGSTOP of `scan --sim`: ngarig and the simulated drive held up together)
# is not a lost heartbeat on either side: the scan completes.
ngarig_add_script_test(app/ngarig_scan_survives_host_pauses LABELS integration TIMEOUT 180
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/host_pause.py $<TARGET_FILE:ngarig>
          ${CMAKE_CURRENT_BINARY_DIR}/host_pause_work)

# The bad-input corpus (issue #22): every command that reads a file x the classes of bad input that apply
# to its format -> exit 2 naming the file (and the field where one is at fault) within 30 s and 4 GiB.
# The corpus's small session, mesh and CAN-log inputs are also the fuzz targets' seeds (tests/fuzz/corpus).
ngarig_add_script_test(app/ngarig_bad_input_corpus_exits_2_naming_the_file LABELS integration TIMEOUT 600
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/bad_input_corpus.py $<TARGET_FILE:ngarig>
          ${CMAKE_CURRENT_BINARY_DIR}/bad_input_corpus_work)

# The stages as library calls (issue #17): recorded commands read back into their options, the rig
# configuration reaches the stages typed, and a run's cancellation token stops a scan (on the wire).
ngarig_add_gtest(app_stages_test MODULE app LABELS integration TIMEOUT 300
  SOURCES stages_test.cc
  LINKS ngarig_app nlohmann_json::nlohmann_json)
target_include_directories(app_stages_test PRIVATE ${PROJECT_SOURCE_DIR}/app/src)  # calibrate_stage.h

# `ngarig run` on a full disk (issue #17): a 1 MiB tmpfs in a private mount namespace (unshare): exit 5
# naming the file, the motor stopped (the sim drive's own state), the session whole and resumable; a later
# stage of `run --from` on a disk that holds little more than the copy: exit 5, every file whole. Exit 77
# (skipped, saying why) where no private tmpfs can be mounted.
ngarig_add_script_test(app/ngarig_run_on_a_full_disk_exits_5_with_every_file_whole LABELS integration TIMEOUT 600
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/full_disk.py $<TARGET_FILE:ngarig>
          ${PROJECT_SOURCE_DIR}/tests/data/recorded_teapot/session ${CMAKE_CURRENT_BINARY_DIR}/full_disk_work)
set_tests_properties(app/ngarig_run_on_a_full_disk_exits_5_with_every_file_whole PROPERTIES SKIP_RETURN_CODE 77)

# `ngarig serve` itself, in process: a panel on the virtual bus, the embedded sim rig; Abort and SIGINT
# during the scan stop the motor (checked on the wire), the next press runs, serve exits after its run.
ngarig_add_gtest(app_serve_test MODULE app LABELS integration TIMEOUT 300
  SOURCES serve_test.cc
  LINKS ngarig_app ngarig_sim)
