# config_tests: the configuration library against the embedded default, the example files
# and hand-made broken documents.
add_executable(config_tests config_test.cpp)
target_link_libraries(config_tests PRIVATE lidar::config lidar::proto GTest::gtest_main)
target_compile_definitions(config_tests PRIVATE
  LIDAR_CONFIG_EXAMPLES_DIR="${PROJECT_SOURCE_DIR}/config/examples"
  LIDAR_CONFIG_DEFAULT_FILE="${PROJECT_SOURCE_DIR}/config/default.toml")
lidar_set_warnings(config_tests)
lidar_discover_tests(config_tests DISCOVERY_TIMEOUT 60 LABELS config unit)
