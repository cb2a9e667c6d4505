# mqtt_tests: lidar::mqtt in process: the Homie tree (homie_test), the fleet view (Fleet, its
# table and JSON, the Homie time stamps) and the client (client_test: its bounded queue
# without a broker, and against a real Mosquitto when it is installed). lidarctl fleet and the
# daemon's bridge are tested where they are used (tests/lidarctl, tests/daemon).
add_executable(mqtt_tests
  homie_test.cpp
  fleet_test.cpp
  client_test.cpp
)
target_link_libraries(mqtt_tests PRIVATE lidar::mqtt GTest::gmock GTest::gtest_main)
target_include_directories(mqtt_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests/support)
lidar_set_warnings(mqtt_tests)
# GCC 12 reports -Wnull-dereference inside Boost.Asio's scheduler after inlining.
target_compile_options(mqtt_tests PRIVATE -Wno-null-dereference)
lidar_discover_tests(mqtt_tests DISCOVERY_TIMEOUT 60 LABELS mqtt unit)
