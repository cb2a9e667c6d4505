# lidar::config - the service's typed configuration: one TOML file parsed with toml++,
# validated (unknown keys, types, ranges, then the drivers' and the model's own checks),
# command-line overrides, and the embedded default (config/default.toml).
find_package(PkgConfig REQUIRED)
# Debian's toml++ ships a compiled library (its pkg-config flags set TOML_HEADER_ONLY=0),
# so the parser is not recompiled here; only src/section.cpp and src/config.cpp include the
# header.
pkg_check_modules(TOMLPLUSPLUS REQUIRED IMPORTED_TARGET tomlplusplus)
find_package(fmt REQUIRED)

# The embedded default is config/default.toml, compiled in as a raw string literal.
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS
             ${CMAKE_CURRENT_SOURCE_DIR}/default.toml)
file(READ ${CMAKE_CURRENT_SOURCE_DIR}/default.toml LIDAR_DEFAULT_CONFIG_TEXT)
configure_file(src/default_config.cpp.in ${CMAKE_CURRENT_BINARY_DIR}/default_config.cpp @ONLY)

# lidar::config_section - the public config-section API (section.hpp) that every reader of
# a TOML table uses, the daemon's and each driver's, and ConfigError.
add_library(lidar_config_section
  src/section.cpp
  src/error.cpp
  src/text_file.cpp
)
add_library(lidar::config_section ALIAS lidar_config_section)
target_include_directories(lidar_config_section
  PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
target_compile_features(lidar_config_section PUBLIC cxx_std_20)
target_link_libraries(lidar_config_section PRIVATE PkgConfig::TOMLPLUSPLUS fmt::fmt)
lidar_set_warnings(lidar_config_section)

add_library(lidar_config
  src/config.cpp
  src/config_mqtt.cpp
  ${CMAKE_CURRENT_BINARY_DIR}/default_config.cpp
)
add_library(lidar::config ALIAS lidar_config)
target_compile_features(lidar_config PUBLIC cxx_std_20)
target_link_libraries(lidar_config
  PUBLIC lidar::config_section lidar::driver_registry lidar::model
  PRIVATE PkgConfig::TOMLPLUSPLUS fmt::fmt)
lidar_set_warnings(lidar_config)
