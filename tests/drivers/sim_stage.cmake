# Test sources of this area, relative to tests/drivers/.
list(APPEND LIDAR_DRIVERS_TEST_SOURCES stage_test.cpp sim/loop_test.cpp sim/clock_test.cpp)
