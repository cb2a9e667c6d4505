# lidarctl_tests: runs build/bin/lidarctl against a scripted JSON-RPC server on a temporary
# Unix socket (fake_server.*), checking the requests it sends, its output and exit status;
# compares lidarctl's command table with the daemon's method registry (commands_test); and
# runs lidarctl fleet against a real Mosquitto broker (fleet_test, which publishes through
# lidar::mqtt as the daemon does; it skips where /usr/sbin/mosquitto is not installed).
add_executable(lidarctl_tests
  fake_server.cpp
  lidarctl_run.cpp
  lidarctl_test.cpp
  commands_test.cpp
  fleet_test.cpp
)
find_package(Threads REQUIRED)
target_link_libraries(lidarctl_tests PRIVATE lidarctl_app lidar_daemon_core lidar::proto lidar::mqtt
                      GTest::gmock GTest::gtest_main Threads::Threads)
# GCC 12 reports -Wnull-dereference inside Boost.Asio's scheduler after inlining.
set_source_files_properties(fleet_test.cpp PROPERTIES COMPILE_OPTIONS -Wno-null-dereference)
target_include_directories(lidarctl_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests/daemon)
target_compile_definitions(lidarctl_tests PRIVATE LIDARCTL_EXE="$<TARGET_FILE:lidarctl>")
add_dependencies(lidarctl_tests lidarctl)
lidar_set_warnings(lidarctl_tests)
lidar_discover_tests(lidarctl_tests TEST_PREFIX "lidarctl." DISCOVERY_TIMEOUT 60
                     LABELS tools integration)
