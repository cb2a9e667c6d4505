# Command-line tools built on the project's libraries.
add_subdirectory(lidar-model)
add_subdirectory(lidar-sim-stage)
add_subdirectory(lidar-sim-licel)
add_subdirectory(lidarctl)

install(TARGETS lidarctl lidar-model lidar-sim-stage lidar-sim-licel
  RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
# bash completion (completion/), where bash-completion loads it on first use.
install(FILES ${PROJECT_SOURCE_DIR}/completion/lidarctl ${PROJECT_SOURCE_DIR}/completion/lidar-model
  DESTINATION ${CMAKE_INSTALL_DATADIR}/bash-completion/completions)
