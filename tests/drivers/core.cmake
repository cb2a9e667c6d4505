# Test sources of this area, relative to tests/drivers/.
list(APPEND LIDAR_DRIVERS_TEST_SOURCES error_test.cpp device_test.cpp)
