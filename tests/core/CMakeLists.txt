# core_tests: the vocabulary of lidar::core (Result), on its own and as the drivers' and
# the API's Result aliases.
add_executable(core_tests result_test.cpp)
target_link_libraries(core_tests PRIVATE lidar::core lidar::drivers lidar::proto GTest::gtest_main)
lidar_set_warnings(core_tests)
gtest_discover_tests(core_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS "unit;core")
