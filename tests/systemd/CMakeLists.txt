# systemd.verify: installs the build tree into a scratch root, then checks the installed
# unit (systemd-analyze verify and security), the sysusers.d file and the udev rules.
# Skipped (exit 77) while the lidar-focusd binary is not installed. See verify.sh.
add_test(NAME systemd.verify
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/verify.sh ${CMAKE_BINARY_DIR} ${CMAKE_COMMAND})
set_tests_properties(systemd.verify PROPERTIES
  SKIP_RETURN_CODE 77
  LABELS "systemd;integration"
  TIMEOUT 120)
