# build/bin/lidar-model: the capture-efficiency model on the command line (Table 1, the
# paper's design procedure, eta(z) of any scene). Argument parsing is the tool's own.
add_executable(lidar-model
  main.cpp
  app.cpp
  cli.cpp
  records.cpp
  receiver_design.cpp
  table1.cpp
  design.cpp
  efficiency.cpp
)
target_link_libraries(lidar-model PRIVATE lidar::model)
lidar_set_warnings(lidar-model)
