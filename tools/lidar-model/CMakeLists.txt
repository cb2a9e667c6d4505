# build/bin/lidar-model: the capture-efficiency model on the command line (Table 1, the
# paper's design procedure, eta(z) of any scene) and the focus calibration (simulated
# profiles, the fit of the infinity focus, the design of a scan). Argument parsing is the
# tool's own; the profiles file is read with Boost.JSON (header-only, compiled in
# profiles_file.cpp).
add_executable(lidar-model
  main.cpp
  app.cpp
  cli.cpp
  records.cpp
  json_writer.cpp
  file_io.cpp
  scene_options.cpp
  profiles_file.cpp
  receiver_design.cpp
  table1.cpp
  design.cpp
  efficiency.cpp
  simulate.cpp
  calibrate.cpp
  plan.cpp
  licel.cpp
  export_scc.cpp
)
# lidar::formats reads Licel files; lidar::config reads a daemon configuration for
# calibrate --licel (the instrument exactly as lidar-focusd knows it).
target_link_libraries(lidar-model PRIVATE lidar::model lidar::formats lidar::config lidar::version
                      Boost::headers)
lidar_set_warnings(lidar-model)
