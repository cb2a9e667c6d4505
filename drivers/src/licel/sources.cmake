# Sources of this area, appended to LIDAR_DRIVERS_SOURCES (paths relative to drivers/).
# digitizer.cpp and push.cpp are the only files of lidar::drivers that compile Boost.Asio
# (through digitizer_impl.hpp).
list(APPEND LIDAR_DRIVERS_SOURCES
  src/licel/error.cpp
  src/licel/protocol.cpp
  src/licel/profile.cpp
  src/licel/digitizer.cpp
  src/licel/push.cpp
  src/licel/entry.cpp
)
list(APPEND LIDAR_DIGITIZER_ENTRIES licel_digitizer)
