# lidar::model - capture efficiency, range-binned signal, focus estimation and
# misalignment detection: pure computation, no I/O, no threads.
add_library(lidar_model
  src/parameters.cpp
  src/design.cpp
  src/exact.cpp
  src/grid_interpolation.cpp
  src/blur.cpp
  src/monte_carlo.cpp
  src/atmosphere.cpp
  src/signal.cpp
  src/shape_model.cpp
  src/fit_data.cpp
  src/focus.cpp
  src/plan.cpp
  src/lateral.cpp
  src/monitor.cpp
)
add_library(lidar::model ALIAS lidar_model)
target_include_directories(lidar_model PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
# Boost.Math is used in the implementation only; it stays out of the public headers.
target_link_libraries(lidar_model PRIVATE Boost::headers)
target_compile_features(lidar_model PUBLIC cxx_std_20)
# The ray trace promises bit-identical results for a seed on every platform: no fused
# multiply-add contraction (which aarch64 or -march=native builds would otherwise do).
target_compile_options(lidar_model PRIVATE -ffp-contract=off)
lidar_set_warnings(lidar_model)
# Optimised even in Debug and sanitizer builds when asked (LIDAR_OPTIMIZE_MODEL, see the
# top-level CMakeLists.txt); the later -O2 overrides the build type's -O0.
if(LIDAR_OPTIMIZE_MODEL)
  target_compile_options(lidar_model PRIVATE -O2)
endif()
# ThreadSanitizer leaves the model uninstrumented: its instrumentation of every load and
# store made the scan planning take ~50 s even at -O2, past the end-to-end tests' limits,
# and starved the simulated laser of CPU. The model is pure computation on what it is given
# (no threads, no shared state); the daemon and the simulated digitizer hand it scenes they
# copied, so a race on shared data still shows at that copy, in instrumented code.
if(LIDAR_SANITIZE MATCHES "thread")
  target_compile_options(lidar_model PRIVATE -fno-sanitize=thread)
endif()
