# lidar::drivers - the hardware seams (focus stage, laser trigger, digitizer), their real
# drivers (Modbus RTU/TCP, Pololu Tic over USB, GPIO, Licel TCP) and simulated ones.
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBMODBUS REQUIRED IMPORTED_TARGET GLOBAL libmodbus)
pkg_check_modules(LIBUSB REQUIRED IMPORTED_TARGET GLOBAL libusb-1.0)
pkg_check_modules(LIBGPIOD REQUIRED IMPORTED_TARGET GLOBAL libgpiod)
find_package(Threads REQUIRED)
# std::format is not in GCC 12; {fmt} (Debian libfmt-dev, also what spdlog uses) stands in.
find_package(fmt REQUIRED)

# Each area lists its own sources in a fragment, so the areas can grow independently.
set(LIDAR_DRIVERS_SOURCES
  src/error.cpp
  src/axis.cpp
  src/stage.cpp
)
include(src/modbus/sources.cmake)
include(src/usb/sources.cmake)
include(src/gpio/sources.cmake)
include(src/licel/sources.cmake)
include(src/sim/stage.cmake)
include(src/sim/trigger.cmake)
include(src/sim/digitizer.cmake)

add_library(lidar_drivers ${LIDAR_DRIVERS_SOURCES})
add_library(lidar::drivers ALIAS lidar_drivers)
target_include_directories(lidar_drivers
  PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_compile_features(lidar_drivers PUBLIC cxx_std_20)
# The simulated digitizer's public configuration holds a lidar::model scene.
target_link_libraries(lidar_drivers
  PUBLIC lidar::core lidar::model Threads::Threads
  PRIVATE fmt::fmt Boost::headers PkgConfig::LIBMODBUS PkgConfig::LIBUSB PkgConfig::LIBGPIOD)
lidar_set_warnings(lidar_drivers)
if(LIDAR_BUILD_FUZZERS)
  # clang 14 cannot assemble Asio's coroutines with sanitizer instrumentation ("Cannot
  # represent a difference across sections"); the Licel driver is not a fuzz target.
  set_source_files_properties(src/licel/digitizer.cpp PROPERTIES COMPILE_OPTIONS
    "-fno-sanitize=all;-fsanitize-coverage=0")
endif()
