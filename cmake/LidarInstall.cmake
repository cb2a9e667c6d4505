# Where `cmake --install` puts the project's files, and the files whose text names those
# places (docs/DEPLOYMENT.md, "Install"). Every program goes to the GNU install dirs (the
# daemon to sbin, the tools to bin); the systemd unit, the sysusers.d file and the man pages
# are written at install time by cmake/install_paths.cmake, so that their paths follow the
# prefix wherever it is given: at configure time (-DCMAKE_INSTALL_PREFIX=/usr) or at
# install time (cmake --install build --prefix /usr), and DESTDIR moves them all alike.
include(GNUInstallDirs)

# Destinations, relative to the install prefix (or absolute). systemd and udev look in
# <prefix>/lib/..., never in a multiarch libdir, hence "lib" rather than
# CMAKE_INSTALL_LIBDIR. With the prefix /usr (a package) these are /usr/lib/systemd/system
# etc.; with /usr/local they are /usr/local/lib/..., which systemd, systemd-sysusers and
# udev also search.
set(LIDAR_SYSTEMD_UNIT_DIR "lib/systemd/system" CACHE STRING
  "Where the systemd unit is installed (relative to CMAKE_INSTALL_PREFIX, or absolute)")
set(LIDAR_SYSUSERS_DIR "lib/sysusers.d" CACHE STRING
  "Where the sysusers.d file is installed (relative to CMAKE_INSTALL_PREFIX, or absolute)")
set(LIDAR_UDEV_RULES_DIR "lib/udev/rules.d" CACHE STRING
  "Where the udev rules are installed (relative to CMAKE_INSTALL_PREFIX, or absolute)")

# The same check as at install time, on the configured paths: a prefix the unit cannot
# name fails here, with the reason, rather than at install.
foreach(dir CMAKE_INSTALL_PREFIX CMAKE_INSTALL_SBINDIR CMAKE_INSTALL_BINDIR
            CMAKE_INSTALL_SYSCONFDIR CMAKE_INSTALL_DOCDIR CMAKE_INSTALL_MANDIR
            CMAKE_INSTALL_DATADIR LIDAR_SYSTEMD_UNIT_DIR LIDAR_SYSUSERS_DIR LIDAR_UDEV_RULES_DIR)
  if("${${dir}}" MATCHES "[ \t\r\n\"'\\\\%$;]")
    message(FATAL_ERROR
      "${dir} '${${dir}}' contains white space, a quote, a backslash, %, $ or ;, which the "
      "systemd unit (ExecStart=, --config) cannot name: choose another path")
  endif()
endforeach()
if(NOT IS_ABSOLUTE "${CMAKE_INSTALL_PREFIX}")
  message(FATAL_ERROR "CMAKE_INSTALL_PREFIX '${CMAKE_INSTALL_PREFIX}' is not an absolute path")
endif()

# What the install script needs to know of this configuration: the relative (or absolute)
# directories; the prefix is the install's own.
set(LIDAR_INSTALL_PRELUDE "")
foreach(pair SBINDIR=CMAKE_INSTALL_SBINDIR BINDIR=CMAKE_INSTALL_BINDIR
             SYSCONFDIR=CMAKE_INSTALL_SYSCONFDIR DOCDIR=CMAKE_INSTALL_DOCDIR
             MANDIR=CMAKE_INSTALL_MANDIR DATADIR=CMAKE_INSTALL_DATADIR
             UNIT_DIR=LIDAR_SYSTEMD_UNIT_DIR SYSUSERS_DIR=LIDAR_SYSUSERS_DIR
             UDEV_RULES_DIR=LIDAR_UDEV_RULES_DIR)
  string(REPLACE "=" ";" pair "${pair}")
  list(GET pair 0 kind)
  list(GET pair 1 var)
  string(APPEND LIDAR_INSTALL_PRELUDE "set(LIDAR_REL_${kind} \"${${var}}\")\n")
endforeach()
string(APPEND LIDAR_INSTALL_PRELUDE
  "set(LIDAR_INSTALL_STAGING \"${PROJECT_BINARY_DIR}/install-staging\")\n"
  "include(\"${PROJECT_SOURCE_DIR}/cmake/install_paths.cmake\")\n")

# Installs TEMPLATE as NAME in SUBDIR ("" for none) of the directory of kind KIND (SBINDIR
# BINDIR DOCDIR MANDIR UNIT_DIR SYSUSERS_DIR UDEV_RULES_DIR), its @LIDAR_<NAME>@
# placeholders replaced by this install's paths (cmake/install_paths.cmake lists them).
function(lidar_install_configured template kind subdir name)
  install(CODE "${LIDAR_INSTALL_PRELUDE}lidar_install_configured(\"${template}\" ${kind} \"${subdir}\" \"${name}\")")
endfunction()
