# lidarctl_tests: runs build/bin/lidarctl against a scripted JSON-RPC server on a temporary
# Unix socket (fake_server.*), checking the requests it sends, its output and exit status;
# and compares lidarctl's command table with the daemon's method registry (commands_test).
add_executable(lidarctl_tests
  fake_server.cpp
  lidarctl_run.cpp
  lidarctl_test.cpp
  commands_test.cpp
)
find_package(Threads REQUIRED)
target_link_libraries(lidarctl_tests PRIVATE lidarctl_app lidar_daemon_core lidar::proto
                      GTest::gmock GTest::gtest_main Threads::Threads)
target_include_directories(lidarctl_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests/daemon)
target_compile_definitions(lidarctl_tests PRIVATE LIDARCTL_EXE="$<TARGET_FILE:lidarctl>")
add_dependencies(lidarctl_tests lidarctl)
lidar_set_warnings(lidarctl_tests)
lidar_discover_tests(lidarctl_tests TEST_PREFIX "lidarctl." DISCOVERY_TIMEOUT 60
                     LABELS tools integration)
