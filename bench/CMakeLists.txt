find_package(benchmark REQUIRED)

add_executable(model_bench model_bench.cpp)
target_link_libraries(model_bench PRIVATE lidar::model benchmark::benchmark)
lidar_set_warnings(model_bench)

add_executable(focus_bench focus_bench.cpp)
target_link_libraries(focus_bench PRIVATE lidar::model benchmark::benchmark)
lidar_set_warnings(focus_bench)

# drivers_bench: data paths of the drivers against their simulators (Modbus poll rate and
# move-done latency, Licel profile throughput, simulated digitizer). Each area lists its
# sources in a fragment under bench/drivers/.
set(LIDAR_DRIVERS_BENCH_SOURCES bench/drivers/main.cpp)
include(drivers/modbus.cmake)
include(drivers/licel.cmake)
list(TRANSFORM LIDAR_DRIVERS_BENCH_SOURCES PREPEND ${PROJECT_SOURCE_DIR}/)
add_executable(drivers_bench ${LIDAR_DRIVERS_BENCH_SOURCES})
# Benchmarks start the simulator servers through the tests' process helper.
target_include_directories(drivers_bench PRIVATE ${PROJECT_SOURCE_DIR}/drivers/src ${PROJECT_SOURCE_DIR}/tests/drivers)
target_link_libraries(drivers_bench PRIVATE lidar::drivers lidar::drivers_sim benchmark::benchmark Boost::headers)
target_compile_definitions(drivers_bench PRIVATE LIDAR_BIN_DIR="${LIDAR_OUTPUT_DIRECTORY}")
lidar_set_warnings(drivers_bench)

# api_bench: status.get latency through the real lidar-focusd (started as a child process on
# simulated hardware) with 64 concurrent clients and with one.
find_package(Threads REQUIRED)
add_executable(api_bench ${PROJECT_SOURCE_DIR}/bench/daemon/api_bench.cpp)
target_link_libraries(api_bench PRIVATE lidar::proto Boost::headers benchmark::benchmark Threads::Threads)
target_compile_definitions(api_bench PRIVATE LIDAR_BIN_DIR="${LIDAR_OUTPUT_DIRECTORY}")
add_dependencies(api_bench lidar-focusd)
lidar_set_warnings(api_bench)
# GCC 12 reports -Wnull-dereference inside Boost.Asio after inlining (not in this code).
target_compile_options(api_bench PRIVATE -Wno-null-dereference)

# lidar-soak: 24 hours of simulated instrument time with faults injected at random and the
# safety and durability invariants checked after every event (docs/RELIABILITY.md). Not a
# Google Benchmark program: it reports violations and figures, and exits 1 on a violation.
add_executable(lidar-soak ${PROJECT_SOURCE_DIR}/bench/soak/soak.cpp)
target_link_libraries(lidar-soak PRIVATE lidarctl_connection)
target_compile_definitions(lidar-soak PRIVATE LIDAR_BIN_DIR="${LIDAR_OUTPUT_DIRECTORY}")
add_dependencies(lidar-soak lidar-focusd)
lidar_set_warnings(lidar-soak)
if(LIDAR_BUILD_TESTS)
  # Two simulated hours (about 20 s): the soak itself must keep working. The 24-hour run and
  # its figures are in docs/RELIABILITY.md.
  add_test(NAME soak.short COMMAND lidar-soak --hours 2 --time-scale 500 --seed 7)
  set_tests_properties(soak.short PROPERTIES LABELS acceptance TIMEOUT 300)
endif()

# mqtt_fleet_load: one MQTT broker, N simulated instruments (bench/mqtt/).
add_subdirectory(mqtt)
