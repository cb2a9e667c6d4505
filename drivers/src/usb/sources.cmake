# Sources of this area, appended to LIDAR_DRIVERS_SOURCES (paths relative to drivers/).
list(APPEND LIDAR_DRIVERS_SOURCES
  src/usb/usb_error.cpp
  src/usb/libusb.cpp
  src/usb/libusb_transport.cpp
  src/usb/tic_protocol.cpp
  src/usb/tic_axis.cpp
  src/usb/entry.cpp)
list(APPEND LIDAR_STAGE_ENTRIES tic_stage)
