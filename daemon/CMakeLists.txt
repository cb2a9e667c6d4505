# lidar-focusd: the service. lidar_daemon_core holds everything but main() (Licel raw data
# files, the state directory, the instrument, the API server and the methods it serves) so
# that the unit tests link the code the daemon runs; the end-to-end tests run the real binary.
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBSYSTEMD REQUIRED IMPORTED_TARGET GLOBAL libsystemd)
find_package(spdlog REQUIRED)

# The web page (web/, docs/WEB.md), compiled into the daemon: its own files, and uPlot as npm
# installed it from web/package-lock.json (scripts/install-deps.sh runs `npm ci`). Nothing is
# fetched or read from the disk at run time.
set(LIDAR_WEB_DIR ${PROJECT_SOURCE_DIR}/web)
set(LIDAR_UPLOT_DIR ${LIDAR_WEB_DIR}/node_modules/uplot/dist)
if(NOT EXISTS ${LIDAR_UPLOT_DIR}/uPlot.iife.min.js OR NOT EXISTS ${LIDAR_UPLOT_DIR}/uPlot.min.css)
  message(FATAL_ERROR
    "the web page needs uPlot in ${LIDAR_UPLOT_DIR}: run scripts/install-deps.sh "
    "(or `npm ci --prefix web`), which installs the versions web/package-lock.json pins")
endif()
set(LIDAR_WEB_ASSETS
  "/|text/html|${LIDAR_WEB_DIR}/src/index.html"
  "/app.js|text/javascript|${LIDAR_WEB_DIR}/src/app.js"
  "/style.css|text/css|${LIDAR_WEB_DIR}/src/style.css"
  "/favicon.svg|image/svg+xml|${LIDAR_WEB_DIR}/src/favicon.svg"
  "/favicon.ico|image/svg+xml|${LIDAR_WEB_DIR}/src/favicon.svg"
  "/uPlot.min.js|text/javascript|${LIDAR_UPLOT_DIR}/uPlot.iife.min.js"
  "/uPlot.min.css|text/css|${LIDAR_UPLOT_DIR}/uPlot.min.css"
)
set(LIDAR_WEB_FILES "")
foreach(entry IN LISTS LIDAR_WEB_ASSETS)
  string(REGEX REPLACE "^.*\\|" "" file "${entry}")
  list(APPEND LIDAR_WEB_FILES ${file})
endforeach()
add_custom_command(
  OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/web_assets.cpp
  COMMAND ${CMAKE_COMMAND} -DOUTPUT=${CMAKE_CURRENT_BINARY_DIR}/web_assets.cpp
          "-DASSETS=${LIDAR_WEB_ASSETS}" -P ${PROJECT_SOURCE_DIR}/cmake/embed_web_assets.cmake
  DEPENDS ${LIDAR_WEB_FILES} ${PROJECT_SOURCE_DIR}/cmake/embed_web_assets.cmake
  COMMENT "Embedding the web page"
  VERBATIM)

add_library(lidar_daemon_core STATIC
  src/licel_record.cpp
  src/persistence.cpp
  src/disk_writer.cpp
  src/time_text.cpp
  src/devices.cpp
  src/instrument.cpp
  src/instrument_stage.cpp
  src/instrument_acquire.cpp
  src/instrument_calibrate.cpp
  src/instrument_align.cpp
  src/instrument_monitor.cpp
  src/instrument_view.cpp
  src/api_server.cpp
  src/api_access.cpp
  src/web_server.cpp
  src/mqtt_bridge.cpp
  src/methods.cpp
  ${CMAKE_CURRENT_BINARY_DIR}/web_assets.cpp
)
target_include_directories(lidar_daemon_core
  PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/src>)
target_compile_features(lidar_daemon_core PUBLIC cxx_std_20)
# Boost.JSON is used header-only; lidar::proto compiles its implementation once
# (proto/src/json_impl.cpp) and this library uses that copy.
target_link_libraries(lidar_daemon_core
  PUBLIC lidar::drivers lidar::formats lidar::config lidar::proto lidar::model lidar::mqtt lidar::version Boost::headers
         spdlog::spdlog)
lidar_set_warnings(lidar_daemon_core)

add_executable(lidar-focusd src/main.cpp)
target_link_libraries(lidar-focusd PRIVATE lidar_daemon_core PkgConfig::LIBSYSTEMD)
lidar_set_warnings(lidar-focusd)

# A daemon, run by systemd rather than by users: sbin (docs/DEPLOYMENT.md).
install(TARGETS lidar-focusd RUNTIME DESTINATION ${CMAKE_INSTALL_SBINDIR})
# GCC 12 reports -Wnull-dereference inside Boost.Asio's scheduler after inlining (not in
# project code); the Licel driver's Asio files silence it the same way.
target_compile_options(lidar_daemon_core PRIVATE -Wno-null-dereference)
target_compile_options(lidar-focusd PRIVATE -Wno-null-dereference)
