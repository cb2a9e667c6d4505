# Install-time half of cmake/LidarInstall.cmake: included by the install script
# (cmake_install.cmake), where CMAKE_INSTALL_PREFIX is the prefix of *this* install, whether
# it was fixed at configure time or given now (cmake --install --prefix DIR). The files
# that name install paths (the systemd unit, the sysusers.d file, the man pages) are written
# here from their templates, so that the paths inside them are always where this install
# puts the files.
#
# Set by the configure step before this is included:
#   LIDAR_REL_<KIND>  the GNUInstallDirs value (relative to the prefix, or absolute) of
#                     SBINDIR BINDIR SYSCONFDIR DOCDIR MANDIR DATADIR, and UNIT_DIR
#                     SYSUSERS_DIR UDEV_RULES_DIR (docs/DEPLOYMENT.md)
#   LIDAR_INSTALL_STAGING  a build-tree directory for the written files

# The absolute path of a directory of kind KIND, by GNUInstallDirs' rules (its
# CMAKE_INSTALL_FULL_<dir>): an absolute value as it is; sysconfdir under /etc for the
# prefixes / and /usr, under /etc/opt/<name> for /opt/<name>; otherwise prefix/value.
function(lidar_full_install_dir out kind)
  set(rel "${LIDAR_REL_${kind}}")
  set(prefix "${CMAKE_INSTALL_PREFIX}")
  string(REGEX REPLACE "(.)/+$" "\\1" prefix "${prefix}")
  if(NOT IS_ABSOLUTE "${prefix}")
    message(FATAL_ERROR "the install prefix '${prefix}' is not an absolute path")
  endif()
  if(IS_ABSOLUTE "${rel}")
    set(full "${rel}")
  elseif(kind STREQUAL "SYSCONFDIR" AND (prefix STREQUAL "/" OR prefix STREQUAL "/usr"))
    set(full "/${rel}")
  elseif(kind STREQUAL "SYSCONFDIR" AND prefix MATCHES "^/opt/(.+)$")
    set(full "/${rel}/opt/${CMAKE_MATCH_1}")
  elseif(prefix STREQUAL "/")
    set(full "/${rel}")
  else()
    set(full "${prefix}/${rel}")
  endif()
  # The unit names these paths: systemd splits on white space and expands %, $ and \ in
  # ExecStart=, and a man page would mangle them too.
  if(full MATCHES "[ \t\r\n\"'\\\\%$;]")
    message(FATAL_ERROR
      "install path '${full}' (${kind}) contains white space, a quote, a backslash, %, $ or ;, "
      "which the systemd unit cannot name: choose another prefix")
  endif()
  set(${out} "${full}" PARENT_SCOPE)
endfunction()

foreach(kind SBINDIR BINDIR SYSCONFDIR DOCDIR MANDIR DATADIR UNIT_DIR SYSUSERS_DIR
             UDEV_RULES_DIR)
  lidar_full_install_dir(LIDAR_FULL_${kind} ${kind})
endforeach()
set(LIDAR_FULL_CONFIG_DIR "${LIDAR_FULL_SYSCONFDIR}/lidar-focusd")
set(LIDAR_FULL_CONFIG_FILE "${LIDAR_FULL_CONFIG_DIR}/lidar-focusd.toml")

# ConfigurationDirectory= always means /etc/<name>: set only when that is where the
# configuration is.
if(LIDAR_FULL_CONFIG_DIR STREQUAL "/etc/lidar-focusd")
  set(LIDAR_FULL_UNIT_CONFIGURATION_DIRECTORY
    "# /etc/lidar-focusd: created root-owned 0755 if missing, read-only to the service.\nConfigurationDirectory=lidar-focusd")
else()
  set(LIDAR_FULL_UNIT_CONFIGURATION_DIRECTORY
    "# No ConfigurationDirectory=: it would mean /etc/lidar-focusd, and this install reads\n# its configuration from ${LIDAR_FULL_CONFIG_DIR} (install prefix ${CMAKE_INSTALL_PREFIX}).")
endif()

# Writes TEMPLATE with every @LIDAR_<NAME>@ of the list below replaced by this install's
# path and installs it as NAME in SUBDIR ("" for none) of the directory of kind KIND. Only
# these placeholders are replaced (not configure_file's @VAR@ in general): help texts copied
# into the man pages may contain other @...@ text, which must stay.
function(lidar_install_configured template kind subdir name)
  file(READ "${template}" text)
  foreach(key SBINDIR BINDIR DOCDIR MANDIR UNIT_DIR SYSUSERS_DIR UDEV_RULES_DIR CONFIG_DIR
              CONFIG_FILE UNIT_CONFIGURATION_DIRECTORY)
    string(REPLACE "@LIDAR_${key}@" "${LIDAR_FULL_${key}}" text "${text}")
  endforeach()
  if(text MATCHES "@LIDAR_[A-Z_]+@")
    message(FATAL_ERROR "${template}: unknown placeholder ${CMAKE_MATCH_0}")
  endif()
  set(staged "${LIDAR_INSTALL_STAGING}/${kind}/${subdir}/${name}")
  file(WRITE "${staged}" "${text}")
  set(destination "${LIDAR_FULL_${kind}}")
  if(NOT subdir STREQUAL "")
    string(APPEND destination "/${subdir}")
  endif()
  file(INSTALL DESTINATION "${destination}" TYPE FILE FILES "${staged}")
endfunction()
