find_package(benchmark REQUIRED)

add_executable(model_bench model_bench.cpp)
target_link_libraries(model_bench PRIVATE lidar::model benchmark::benchmark)
lidar_set_warnings(model_bench)

add_executable(focus_bench focus_bench.cpp)
target_link_libraries(focus_bench PRIVATE lidar::model benchmark::benchmark)
lidar_set_warnings(focus_bench)
