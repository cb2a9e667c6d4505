# build/bin/lidar-sim-licel: a Licel Ethernet controller on the Licel TCP/IP command
# protocol, backed by the simulated digitizer (lidar::drivers' SimDigitizer). It shares
# the protocol codec with the driver (drivers/src/licel/protocol.hpp, compiled once in
# lidar::drivers). server.cpp is its only translation unit with Boost.Asio.
add_executable(lidar-sim-licel main.cpp options.cpp server.cpp follow_stage.cpp)
target_include_directories(lidar-sim-licel PRIVATE ${PROJECT_SOURCE_DIR}/drivers/src)
# lidar::proto: Boost.JSON's implementation, compiled once there (--follow-stage reads the
# daemon's status.get reply).
target_link_libraries(lidar-sim-licel PRIVATE lidar::drivers_sim lidar::proto lidar::version
                      Boost::headers)
lidar_set_warnings(lidar-sim-licel)
