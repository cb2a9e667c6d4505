# Installation and packaging (docs/DEPLOYMENT.md):
# - packaging.install_layout: cmake --install with the configured prefix and with others
#   given at install time; every path the unit and the man pages name is installed.
# - packaging.deb: the Debian packages of scripts/build-deb.sh (built there if missing or
#   not of this tree), lintian, their contents unpacked into a scratch root, the installed
#   daemon and lidarctl run from it, the installed unit checked by systemd-analyze.
add_test(NAME packaging.install_layout
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/install_layout.sh ${PROJECT_SOURCE_DIR}
          ${CMAKE_BINARY_DIR} ${CMAKE_COMMAND})
set_tests_properties(packaging.install_layout PROPERTIES
  SKIP_RETURN_CODE 77
  LABELS "packaging;integration"
  TIMEOUT 300)

add_test(NAME packaging.deb
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/package_test.sh ${PROJECT_SOURCE_DIR}
          ${PROJECT_SOURCE_DIR}/build/deb)
set_tests_properties(packaging.deb PROPERTIES
  SKIP_RETURN_CODE 77
  LABELS "packaging;integration"
  TIMEOUT 1800)
