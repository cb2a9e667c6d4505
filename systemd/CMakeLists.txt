# Installs the systemd unit, sysusers.d and udev files of lidar-focusd, and the example
# configuration. See docs/DEPLOYMENT.md. The programs' own install rules live with their
# targets (daemon/, tools/); the destinations are those of cmake/LidarInstall.cmake, and
# the unit and the sysusers.d file are written at install time with the install's paths
# (ExecStart=<sbindir>/lidar-focusd, --config <sysconfdir>/lidar-focusd/lidar-focusd.toml).
lidar_install_configured(${CMAKE_CURRENT_SOURCE_DIR}/lidar-focusd.service.in
  UNIT_DIR "" lidar-focusd.service)
lidar_install_configured(${CMAKE_CURRENT_SOURCE_DIR}/lidar-focusd.sysusers.conf.in
  SYSUSERS_DIR "" lidar-focusd.conf)
install(FILES 60-lidar-focusd-tic.rules 60-lidar-focusd-gpio.rules
  DESTINATION ${LIDAR_UDEV_RULES_DIR})

# Example configuration: config/examples/sim.toml (simulated stage, trigger and digitizer,
# so that a fresh install starts without touching hardware) becomes
# <sysconfdir>/lidar-focusd/lidar-focusd.toml. Decided at install time, so that the file
# may appear after configuring; skipped when the source tree has none yet. An existing
# lidar-focusd.toml is never overwritten: it is the site's configuration (a package makes
# it a conffile, which dpkg keeps in the same way).
set(LIDAR_EXAMPLE_CONFIG "${PROJECT_SOURCE_DIR}/config/examples/sim.toml")
install(CODE "${LIDAR_INSTALL_PRELUDE}
  set(example \"${LIDAR_EXAMPLE_CONFIG}\")
  set(target \"\$ENV{DESTDIR}\${LIDAR_FULL_CONFIG_FILE}\")
  if(NOT EXISTS \"\${example}\")
    message(STATUS \"Skipping: \${target} (no \${example} in the source tree)\")
  elseif(EXISTS \"\${target}\")
    message(STATUS \"Keeping: \${target} (already present, not overwritten)\")
  else()
    file(INSTALL DESTINATION \"\${LIDAR_FULL_CONFIG_DIR}\" TYPE FILE
      FILES \"\${example}\" RENAME lidar-focusd.toml)
  endif()
")
