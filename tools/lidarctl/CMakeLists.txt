# build/bin/lidarctl: the command-line client of lidar-focusd over its JSON-RPC socket API
# (lidar::proto). Plain POSIX sockets with poll() deadlines; no Asio, but for `lidarctl fleet`
# (fleet.cpp), which asks an MQTT broker through lidar::mqtt's client on an Asio loop.
# The connection (socket, framing, JSON-RPC client) is a library of its own: lidar-soak
# (bench/soak) drives the daemon through the same client. The commands are one too, so that
# tests/lidarctl can compare their table (commands.hpp) with the daemon's methods.
add_library(lidarctl_connection STATIC connection.cpp)
target_include_directories(lidarctl_connection PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}>)
target_link_libraries(lidarctl_connection PUBLIC lidar::proto)
lidar_set_warnings(lidarctl_connection)

find_package(spdlog REQUIRED)
add_library(lidarctl_app STATIC
  app.cpp
  fleet.cpp
  options.cpp
  progress.cpp
)
target_link_libraries(lidarctl_app PUBLIC lidarctl_connection PRIVATE lidar::mqtt lidar::version spdlog::spdlog)
lidar_set_warnings(lidarctl_app)
# GCC 12 reports -Wnull-dereference inside Boost.Asio's scheduler after inlining.
set_source_files_properties(fleet.cpp PROPERTIES COMPILE_OPTIONS -Wno-null-dereference)

add_executable(lidarctl main.cpp)
target_link_libraries(lidarctl PRIVATE lidarctl_app)
lidar_set_warnings(lidarctl)
