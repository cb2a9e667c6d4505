find_package(GTest REQUIRED)
include(GoogleTest)
find_package(Python3 REQUIRED COMPONENTS Interpreter)

# One executable per component, linked against that component's target.
add_executable(model_tests
  model/parameters_test.cpp
  model/geometry_test.cpp
  model/design_test.cpp
  model/exact_test.cpp
  model/hard_cases_test.cpp
  model/blur_test.cpp
  model/monte_carlo_test.cpp
  model/atmosphere_test.cpp
  model/signal_test.cpp
  model/gate_kernel_test.cpp
  model/focus_test.cpp
  model/plan_test.cpp
  model/monitor_test.cpp
)
# geometry_test reaches the model's private geometry header (templated plane geometry).
target_include_directories(model_tests PRIVATE ${PROJECT_SOURCE_DIR}/model/src)
target_link_libraries(model_tests PRIVATE lidar::model GTest::gtest_main)
lidar_set_warnings(model_tests)
gtest_discover_tests(model_tests DISCOVERY_TIMEOUT 60)

add_subdirectory(tools)
add_subdirectory(drivers)
add_subdirectory(config)
add_subdirectory(proto)
add_subdirectory(lidarctl)
add_subdirectory(systemd)
add_subdirectory(vocabulary)

# The focus estimator's acceptance on seeded simulations (docs/CALIBRATION.md): a program
# that prints its tables and fails when a criterion does not hold.
add_executable(focus_validation validation/focus_validation.cpp)
find_package(Threads REQUIRED)
target_link_libraries(focus_validation PRIVATE lidar::model Threads::Threads)
lidar_set_warnings(focus_validation)
add_test(NAME focus.validation COMMAND focus_validation)
set_tests_properties(focus.validation PROPERTIES LABELS validation TIMEOUT 1200)
add_subdirectory(daemon)
add_subdirectory(fuzz)
