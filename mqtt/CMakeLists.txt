# lidar::mqtt - fleet telemetry over MQTT (docs/MQTT.md): the instrument as a Homie 4 device
# (homie.hpp), a libmosquitto client on a Boost.Asio event loop (client.hpp) and the fleet
# view of the retained tree (fleet.hpp). The daemon's bridge, lidarctl fleet and the fleet
# load program (bench/mqtt) share it, so that the load program publishes what a daemon does.
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBMOSQUITTO REQUIRED IMPORTED_TARGET libmosquitto)
find_package(spdlog REQUIRED)
find_package(fmt REQUIRED)

add_library(lidar_mqtt STATIC
  src/client.cpp
  src/homie.cpp
  src/fleet.cpp
)
add_library(lidar::mqtt ALIAS lidar_mqtt)
target_include_directories(lidar_mqtt PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
target_compile_features(lidar_mqtt PUBLIC cxx_std_20)
# Boost.JSON header-only, its implementation compiled once in lidar::proto.
target_link_libraries(lidar_mqtt
  PUBLIC lidar::proto Boost::headers
  PRIVATE PkgConfig::LIBMOSQUITTO spdlog::spdlog fmt::fmt)
lidar_set_warnings(lidar_mqtt)
# GCC 12 reports -Wnull-dereference inside Boost.Asio's scheduler after inlining.
target_compile_options(lidar_mqtt PRIVATE -Wno-null-dereference)
