# Command-line tools built on the project's libraries.
add_subdirectory(lidar-model)
