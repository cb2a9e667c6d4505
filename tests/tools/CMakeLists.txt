# tools_tests: runs build/bin/lidar-model as a subprocess and checks its stdout, stderr and
# exit status; links lidar::model to compare the printed numbers with the library's.
add_executable(tools_tests lidar_model_cli_test.cpp)
target_link_libraries(tools_tests PRIVATE lidar::model GTest::gtest_main)
target_compile_definitions(tools_tests PRIVATE LIDAR_MODEL_EXE="$<TARGET_FILE:lidar-model>")
add_dependencies(tools_tests lidar-model)
lidar_set_warnings(tools_tests)
gtest_discover_tests(tools_tests TEST_PREFIX "lidar-model." DISCOVERY_TIMEOUT 60)
