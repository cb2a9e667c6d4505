# Test sources of this area, relative to tests/drivers/.
# The Licel tests run build/bin/lidar-sim-licel (found through LIDAR_BIN_DIR), so the
# test executable depends on it (tests/drivers/CMakeLists.txt adds the dependency).
list(APPEND LIDAR_DRIVERS_TEST_SOURCES
  licel/protocol_test.cpp
  licel/digitizer_test.cpp
  licel/library_sequence_test.cpp
  licel/server_process.cpp)
