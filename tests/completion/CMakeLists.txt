# completion.bash: the bash completion of lidarctl and lidar-model (completion/), called as
# bash calls it, against the built programs: what it offers must be what they take, and
# their --help's commands and options must all be offered. See completion_test.sh.
# It runs the programs (never reaching a daemon: the socket it names does not exist), hence
# the integration tier. Without bash it is skipped (exit 77) instead of failing.
find_program(LIDAR_BASH bash)
if(LIDAR_BASH)
  add_test(NAME completion.bash
    COMMAND ${LIDAR_BASH} ${CMAKE_CURRENT_SOURCE_DIR}/completion_test.sh
            ${PROJECT_SOURCE_DIR}/completion ${LIDAR_OUTPUT_DIRECTORY})
else()
  add_test(NAME completion.bash
    COMMAND ${Python3_EXECUTABLE} -c "print('completion.bash: skipped: no bash'); raise SystemExit(77)")
endif()
set_tests_properties(completion.bash PROPERTIES
  SKIP_RETURN_CODE 77
  LABELS "completion;integration"
  TIMEOUT 180)
