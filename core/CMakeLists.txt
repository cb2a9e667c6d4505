# lidar::core - the vocabulary every other library of the tree shares (header-only): for
# now the Result type that carries a value or the error that says why there is none.
add_library(lidar_core INTERFACE)
add_library(lidar::core ALIAS lidar_core)
target_include_directories(lidar_core
  INTERFACE $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
target_compile_features(lidar_core INTERFACE cxx_std_20)
