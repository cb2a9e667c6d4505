# proto_tests: the JSON-RPC codec, parameter helpers, line framer, notification table and
# method registry of lidar::proto; the table is compared with the headings of proto/API.md
# (the daemon's methods are compared with it in tests/daemon).
add_executable(proto_tests
  codec_test.cpp
  params_test.cpp
  framer_test.cpp
  methods_test.cpp
  registry_test.cpp
  failing_allocation.cpp
)
target_link_libraries(proto_tests PRIVATE lidar::proto GTest::gmock GTest::gtest_main)
target_compile_definitions(proto_tests PRIVATE
  LIDAR_PROTO_API_MD="${PROJECT_SOURCE_DIR}/proto/API.md")
lidar_set_warnings(proto_tests)
lidar_discover_tests(proto_tests DISCOVERY_TIMEOUT 60 LABELS proto unit)
