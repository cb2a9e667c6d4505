# Man pages, generated from the programs' own --help texts so that they cannot drift from
# them: help2man runs each built program and adds the sections of man/<program>.h2m (NAME,
# FILES, SEE ALSO ...). The configuration file's page, lidar-focusd.toml(5), is made from
# config/README.md, the configuration reference, with the embedded default configuration
# as its example (scripts/config-manpage.py). The pages name install paths as
# @LIDAR_...@ placeholders, replaced at install time with the install's own
# (cmake/install_paths.cmake). Off with -DLIDAR_BUILD_MANPAGES=OFF (the sanitizer presets).
option(LIDAR_BUILD_MANPAGES "Generate and install the man pages (needs help2man, python3)" ON)
if(NOT LIDAR_BUILD_MANPAGES)
  return()
endif()
find_program(HELP2MAN help2man)
find_package(Python3 COMPONENTS Interpreter)
if(NOT HELP2MAN OR NOT Python3_Interpreter_FOUND)
  message(FATAL_ERROR
    "the man pages need help2man and python3 (apt-get install help2man python3, which "
    "scripts/install-deps.sh does), or configure with -DLIDAR_BUILD_MANPAGES=OFF")
endif()

# help2man and the page of section 5 date the pages; both honour SOURCE_DATE_EPOCH
# (dpkg-buildpackage sets it from debian/changelog), so a package build is reproducible.
string(TIMESTAMP LIDAR_MANPAGE_DATE "%Y-%m-%d" UTC)
set(man_dir ${CMAKE_CURRENT_BINARY_DIR})
set(pages "")

# program section description
function(lidar_help2man program section)
  set(page ${man_dir}/${program}.${section})
  set(include ${CMAKE_CURRENT_SOURCE_DIR}/${program}.h2m)
  add_custom_command(OUTPUT ${page}
    COMMAND ${HELP2MAN} --no-info --section=${section}
            --version-string=${LIDAR_PACKAGE_VERSION} --include=${include}
            --output=${page} $<TARGET_FILE:${program}>
    DEPENDS ${program} ${include}
    COMMENT "Man page ${program}(${section})"
    VERBATIM)
  set(kind_dir man${section})
  lidar_install_configured(${page} MANDIR ${kind_dir} ${program}.${section})
  set(pages ${pages} ${page} PARENT_SCOPE)
endfunction()

lidar_help2man(lidar-focusd 8)
lidar_help2man(lidarctl 1)
lidar_help2man(lidar-model 1)
lidar_help2man(lidar-sim-stage 1)
lidar_help2man(lidar-sim-licel 1)

set(config_page ${man_dir}/lidar-focusd.toml.5)
add_custom_command(OUTPUT ${config_page}
  COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/scripts/config-manpage.py
          --readme ${PROJECT_SOURCE_DIR}/config/README.md
          --default ${PROJECT_SOURCE_DIR}/config/default.toml
          --version ${LIDAR_PACKAGE_VERSION} --date ${LIDAR_MANPAGE_DATE}
          --output ${config_page}
  DEPENDS ${PROJECT_SOURCE_DIR}/scripts/config-manpage.py
          ${PROJECT_SOURCE_DIR}/config/README.md ${PROJECT_SOURCE_DIR}/config/default.toml
  COMMENT "Man page lidar-focusd.toml(5)"
  VERBATIM)
lidar_install_configured(${config_page} MANDIR man5 lidar-focusd.toml.5)
list(APPEND pages ${config_page})

add_custom_target(manpages ALL DEPENDS ${pages})
