# mqtt_fleet_load: N simulated instruments (lidar::mqtt clients publishing what the daemon's
# bridge publishes) against a mosquitto it starts itself on a free loopback port; broker CPU
# and memory, message rates and end-to-end latency (docs/BENCHMARKS.md, "MQTT fleet
# telemetry: one broker, N instruments").
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBMOSQUITTO REQUIRED IMPORTED_TARGET libmosquitto)
find_package(spdlog REQUIRED)
find_package(Threads REQUIRED)
add_executable(mqtt_fleet_load fleet_load.cpp)
# spdlog: to quiet N clients' connection lines (the one logger lidar::mqtt writes to);
# libmosquitto: the subscriber's own poll() loop (subscriber.hpp says why).
target_link_libraries(mqtt_fleet_load PRIVATE
  lidar::mqtt benchmark::benchmark spdlog::spdlog PkgConfig::LIBMOSQUITTO Threads::Threads)
lidar_set_warnings(mqtt_fleet_load)
# GCC 12 reports -Wnull-dereference inside Boost.Asio after inlining (not in this code).
target_compile_options(mqtt_fleet_load PRIVATE -Wno-null-dereference)
