# Sources of this area, appended to LIDAR_DRIVERS_SOURCES (paths relative to drivers/).
# digitizer.cpp is the only file of lidar::drivers that compiles Boost.Asio.
list(APPEND LIDAR_DRIVERS_SOURCES
  src/licel/error.cpp
  src/licel/protocol.cpp
  src/licel/digitizer.cpp
  src/licel/entry.cpp
)
list(APPEND LIDAR_DIGITIZER_ENTRIES licel_digitizer)
