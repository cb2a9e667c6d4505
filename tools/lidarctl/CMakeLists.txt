# build/bin/lidarctl: the command-line client of lidar-focusd over its JSON-RPC socket API
# (lidar::proto). Plain POSIX sockets with poll() deadlines; no Asio.
# The connection (socket, framing, JSON-RPC client) is a library of its own: lidar-soak
# (bench/soak) drives the daemon through the same client.
add_library(lidarctl_connection STATIC connection.cpp)
target_include_directories(lidarctl_connection PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}>)
target_link_libraries(lidarctl_connection PUBLIC lidar::proto)
lidar_set_warnings(lidarctl_connection)

add_executable(lidarctl
  main.cpp
  app.cpp
  options.cpp
  progress.cpp
)
target_link_libraries(lidarctl PRIVATE lidarctl_connection)
target_compile_definitions(lidarctl PRIVATE LIDAR_VERSION="${PROJECT_VERSION}")
lidar_set_warnings(lidarctl)
