# build/bin/lidar-sim-stage: a Modbus slave (libmodbus, RTU or TCP) exposing a motor
# controller's register map, backed by the simulated stage mechanism. The emulations and
# the request decoding are a library of their own, free of libmodbus, which the fuzz
# tests (tests/fuzz) link as well.
add_library(lidar_sim_stage_core STATIC emulation.cpp request.cpp)
target_include_directories(lidar_sim_stage_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(lidar_sim_stage_core PUBLIC lidar::drivers_sim)
lidar_set_warnings(lidar_sim_stage_core)

add_executable(lidar-sim-stage main.cpp)
target_link_libraries(lidar-sim-stage PRIVATE lidar_sim_stage_core lidar::version PkgConfig::LIBMODBUS)
lidar_set_warnings(lidar-sim-stage)
