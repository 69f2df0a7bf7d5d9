# Tests that need a real SocketCAN interface (a vcan). They carry the label "vcan": the main
# test run (`ctest -LE vcan`, the release/ci/asan test presets) leaves them out, and
# tests/vcan/run-vcan-suite runs them (`ctest -L vcan`) either natively, when this kernel can
# create a vcan interface, or inside a throwaway QEMU VM with a Debian kernel that has CAN
# (see docs/vcan.md). The interface is named by NGARIG_VCAN_IFACE (default vcan0).
ngarig_add_gtest(vcan_raw_socket_test MODULE vcan LABELS vcan SOURCES raw_socket_test.cc)
ngarig_add_gtest(vcan_socketcan_bus_test MODULE vcan LABELS vcan SOURCES socketcan_bus_test.cc LINKS ngarig_firmware_iface)
# kill -9 of ngarig mid-move with two processes: the drive's own supervision (0x1016, 0x6007)
# stops the motor within 2 heartbeat periods, judged on the wire by python-can (issue #20).
find_package(Python3 COMPONENTS Interpreter)
# The interpreter that has python-can, resolved to its real path (a pyenv shim needs the user's
# environment, which the vcan VM's chroot does not have). Without one the test still runs, and
# skips loudly (exit 77: the vcan suite then says NOT PASSED).
set(NGARIG_PYTHON_CAN "")
foreach(_py ${Python3_EXECUTABLE} /usr/bin/python3)
  execute_process(COMMAND ${_py} -c "import can, sys; print(sys.executable, end='')"
    RESULT_VARIABLE _rc OUTPUT_VARIABLE _exe ERROR_QUIET)
  if(_rc EQUAL 0 AND EXISTS "${_exe}")
    set(NGARIG_PYTHON_CAN "${_exe}")
    break()
  endif()
endforeach()
if(NOT NGARIG_PYTHON_CAN AND Python3_Interpreter_FOUND)
  message(STATUS "vcan: no python3 with python-can; vcan/SupervisionKill will skip (apt-get install python3-can)")
  set(NGARIG_PYTHON_CAN ${Python3_EXECUTABLE})
endif()
if(NGARIG_PYTHON_CAN)
  ngarig_add_script_test(vcan/SupervisionKill.TheDriveQuickStopsWithinTwoHeartbeatPeriodsOfAKilledNgarig
    LABELS vcan TIMEOUT 300
    COMMAND ${NGARIG_PYTHON_CAN} ${CMAKE_CURRENT_SOURCE_DIR}/supervision_kill_test.py $<TARGET_FILE:ngarig>)
  set_tests_properties(vcan/SupervisionKill.TheDriveQuickStopsWithinTwoHeartbeatPeriodsOfAKilledNgarig
    PROPERTIES SKIP_RETURN_CODE 77)
  # The camera through a real kernel V4L2 driver (vivid, which the harness loads in the VM), the drive
  # over the vcan, python-can on the wire: a clean scan and vivid's fault controls (issue #21).
  ngarig_add_script_test(vcan/V4l2Vivid.ScansAndSurvivesEveryVividFault
    LABELS vcan v4l2 TIMEOUT 900
    COMMAND ${NGARIG_PYTHON_CAN} ${CMAKE_CURRENT_SOURCE_DIR}/v4l2_vivid_test.py $<TARGET_FILE:ngarig>)
  set_tests_properties(vcan/V4l2Vivid.ScansAndSurvivesEveryVividFault PROPERTIES SKIP_RETURN_CODE 77)
  # The whole rig over kernel interfaces: the drive, the rendered camera feeding v4l2loopback
  # (`ngarig sim camera`) and `ngarig run --camera /dev/videoN` as three processes, held to the same
  # run with the rendered camera inside ngarig (issue #21).
  ngarig_add_script_test(vcan/V4l2Loopback.TheOneButtonOverKernelInterfacesMatchesTheInProcessCamera
    LABELS vcan v4l2 TIMEOUT 1200
    COMMAND ${NGARIG_PYTHON_CAN} ${CMAKE_CURRENT_SOURCE_DIR}/v4l2loopback_run_test.py $<TARGET_FILE:ngarig>)
  set_tests_properties(vcan/V4l2Loopback.TheOneButtonOverKernelInterfacesMatchesTheInProcessCamera
    PROPERTIES SKIP_RETURN_CODE 77)
endif()
