# lidar::core - the vocabulary every other library of the tree shares (header-only): for
# now the Result type that carries a value or the error that says why there is none.
add_library(lidar_core INTERFACE)
add_library(lidar::core ALIAS lidar_core)
target_include_directories(lidar_core
  INTERFACE $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
target_compile_features(lidar_core INTERFACE cxx_std_20)

# lidar::version - the package version and git commit of this build (lidar/core/version.hpp),
# for --version and version.get. The commit is asked from git at every build, and the one
# generated file changes (and is recompiled) only when the answer does. A package build
# gives its full version in LIDAR_PACKAGE_VERSION (debian/rules); a tree without .git may
# give its commit in LIDAR_GIT_COMMIT.
set(LIDAR_PACKAGE_VERSION "${PROJECT_VERSION}" CACHE STRING
  "Version the programs report (default: the project version)")
set(LIDAR_GIT_COMMIT "" CACHE STRING
  "Commit the programs report (default: asked from git; 'unknown' without a checkout)")
set(version_cpp ${CMAKE_CURRENT_BINARY_DIR}/version.cpp)
add_custom_target(lidar_version_source
  COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR}
          -DTEMPLATE=${CMAKE_CURRENT_SOURCE_DIR}/src/version.cpp.in -DOUTPUT=${version_cpp}
          -DLIDAR_PACKAGE_VERSION=${LIDAR_PACKAGE_VERSION}
          -DLIDAR_GIT_COMMIT=${LIDAR_GIT_COMMIT}
          -P ${PROJECT_SOURCE_DIR}/cmake/git_version.cmake
  BYPRODUCTS ${version_cpp}
  COMMENT "Reading the git commit"
  VERBATIM)
add_library(lidar_version STATIC ${version_cpp})
add_library(lidar::version ALIAS lidar_version)
add_dependencies(lidar_version lidar_version_source)
target_link_libraries(lidar_version PUBLIC lidar::core)
lidar_set_warnings(lidar_version)
