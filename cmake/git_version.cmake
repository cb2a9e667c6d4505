# Writes core/src/version.cpp.in to OUTPUT with the package version and the git commit of
# SOURCE_DIR (cmake -P, run by the build at every build: core/CMakeLists.txt). The output
# is rewritten only when its text changes, so an unchanged commit recompiles nothing.
#
#   -DSOURCE_DIR=  the source tree (a git checkout, or not)
#   -DTEMPLATE=    core/src/version.cpp.in
#   -DOUTPUT=      the generated version.cpp
#   -DLIDAR_PACKAGE_VERSION=  e.g. 0.1.0, or the Debian version 0.1.0-1
#   -DLIDAR_GIT_COMMIT=       optional: the commit, for a tree without .git (a tarball);
#                             otherwise asked from git, "unknown" when that fails
if(NOT LIDAR_GIT_COMMIT)
  set(LIDAR_GIT_COMMIT "unknown")
  find_program(GIT git)
  if(GIT AND EXISTS "${SOURCE_DIR}/.git")
    execute_process(COMMAND ${GIT} -C "${SOURCE_DIR}" rev-parse --short=12 HEAD
      OUTPUT_VARIABLE head OUTPUT_STRIP_TRAILING_WHITESPACE RESULT_VARIABLE rc ERROR_QUIET)
    if(rc EQUAL 0 AND head MATCHES "^[0-9a-f]+$")
      set(LIDAR_GIT_COMMIT "${head}")
      # Tracked files that differ from the commit (untracked ones, such as build trees
      # and debian/'s build output, do not count).
      execute_process(COMMAND ${GIT} -C "${SOURCE_DIR}" status --porcelain
                              --untracked-files=no
        OUTPUT_VARIABLE changes RESULT_VARIABLE rc ERROR_QUIET)
      if(NOT rc EQUAL 0 OR NOT changes STREQUAL "")
        string(APPEND LIDAR_GIT_COMMIT "-dirty")
      endif()
    endif()
  endif()
endif()
if(NOT LIDAR_GIT_COMMIT MATCHES "^[0-9A-Za-z.+~-]+$")
  message(FATAL_ERROR "LIDAR_GIT_COMMIT '${LIDAR_GIT_COMMIT}' is not a commit name")
endif()
if(NOT LIDAR_PACKAGE_VERSION MATCHES "^[0-9][0-9A-Za-z.+~-]*$")
  message(FATAL_ERROR "LIDAR_PACKAGE_VERSION '${LIDAR_PACKAGE_VERSION}' is not a version")
endif()
configure_file("${TEMPLATE}" "${OUTPUT}" @ONLY)
