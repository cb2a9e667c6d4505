# build/bin/lidarctl: the command-line client of lidar-focusd over its JSON-RPC socket API
# (lidar::proto). Plain POSIX sockets with poll() deadlines; no Asio.
# The connection (socket, framing, JSON-RPC client) is a library of its own: lidar-soak
# (bench/soak) drives the daemon through the same client. The commands are one too, so that
# tests/lidarctl can compare their table (commands.hpp) with the daemon's methods.
add_library(lidarctl_connection STATIC connection.cpp)
target_include_directories(lidarctl_connection PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}>)
target_link_libraries(lidarctl_connection PUBLIC lidar::proto)
lidar_set_warnings(lidarctl_connection)

add_library(lidarctl_app STATIC
  app.cpp
  options.cpp
  progress.cpp
)
target_link_libraries(lidarctl_app PUBLIC lidarctl_connection)
target_compile_definitions(lidarctl_app PRIVATE LIDAR_VERSION="${PROJECT_VERSION}")
lidar_set_warnings(lidarctl_app)

add_executable(lidarctl main.cpp)
target_link_libraries(lidarctl PRIVATE lidarctl_app)
lidar_set_warnings(lidarctl)
