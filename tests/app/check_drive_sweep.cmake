# Runs `ngarig drive --sim sweep --steps 4` (the scan motion without a camera, real time on the
# in-process simulated drive) and checks the table it prints: four absolute moves of 90 deg, each
# reached within the drive's position window, and a clean exit.
execute_process(COMMAND ${NGARIG} drive --sim sweep --steps 4 OUTPUT_VARIABLE out ERROR_VARIABLE err
                RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "ngarig drive --sim sweep exited ${rc}:\n${out}\n${err}")
endif()
foreach(k 1 2 3 4)
  math(EXPR deg "${k} * 90")
  if(NOT out MATCHES "\n +${k} +${deg}\\.0000 +${deg}\\.0000 +[+-]0\\.0000 +[0-9.]+")
    message(FATAL_ERROR "step ${k} is not reported as commanded and reached at ${deg} deg:\n${out}")
  endif()
endforeach()
if(NOT out MATCHES "done: 4 steps, worst error 0\\.0000 deg")
  message(FATAL_ERROR "no summary line with a zero worst error:\n${out}")
endif()
if(NOT err MATCHES "stopping the motor")
  message(FATAL_ERROR "the motor was not stopped at the end:\n${err}")
endif()
