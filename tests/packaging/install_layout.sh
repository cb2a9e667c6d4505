#!/usr/bin/env bash
# packaging.install_layout: `cmake --install` of the build tree puts every file where the
# files that name it say, whatever the prefix and whenever it is given (docs/DEPLOYMENT.md,
# "Install"):
#   1. the configured prefix, and --prefix /usr, /opt/lidar-focus and a deep scratch prefix
#      given at install time: each into its own DESTDIR, checked by layout.sh (ExecStart=,
#      --config, Documentation=, the sysusers.d file's path, the man pages' paths, every
#      program, its man page and completion);
#   2. the paths follow GNUInstallDirs: /usr puts the configuration in /etc/lidar-focusd
#      (with ConfigurationDirectory=), /opt/lidar-focus in /etc/opt/lidar-focus;
#   3. a prefix the unit cannot name (white space) fails at install time and at configure
#      time, with a message saying why.
# Exit 0, 1 on a failure, 77 (skipped) when the tree was built without man pages.
#
# Usage: install_layout.sh SOURCE_DIR BUILD_DIR [CMAKE]
set -uo pipefail
src=${1:?usage: install_layout.sh SOURCE_DIR BUILD_DIR [CMAKE]}
build=${2:?usage: install_layout.sh SOURCE_DIR BUILD_DIR [CMAKE]}
cmake=${3:-cmake}
failed=0
note() { printf 'install_layout: %s\n' "$*"; }
fail() {
    printf 'install_layout: FAIL: %s\n' "$*"
    failed=1
}
# shellcheck source-path=SCRIPTDIR source=layout.sh
source "$(dirname "$0")/layout.sh"

if ! grep -q '^LIDAR_BUILD_MANPAGES:BOOL=ON' "$build/CMakeCache.txt"; then
    note "SKIP: $build is configured with LIDAR_BUILD_MANPAGES=OFF (no man pages to install)"
    exit 77
fi
work=$(mktemp -d "${TMPDIR:-/tmp}/lidar-install-layout.XXXXXX") || exit 1
trap 'rm -rf "$work"' EXIT

install_into() { # ROOT [--prefix P]
    local root=$1
    shift
    if ! DESTDIR=$root "$cmake" --install "$build" "$@" > "$root.log" 2>&1; then
        tail -n 20 "$root.log"
        fail "cmake --install $* failed"
        return 1
    fi
}
unit_of() { find "$1" -path '*/systemd/system/lidar-focusd.service' -type f | head -n 1; }

# --- 1. and 2. ---
configured=$(sed -n 's/^CMAKE_INSTALL_PREFIX:PATH=//p' "$build/CMakeCache.txt")
install_into "$work/configured" && check_layout "$work/configured"
[[ -x $work/configured$configured/sbin/lidar-focusd ]] ||
    fail "the configured prefix $configured has no sbin/lidar-focusd"

install_into "$work/usr" --prefix /usr && check_layout "$work/usr"
unit=$(unit_of "$work/usr")
grep -q '^ExecStart=/usr/sbin/lidar-focusd --config /etc/lidar-focusd/lidar-focusd.toml$' "$unit" ||
    fail "--prefix /usr: $(grep '^ExecStart=' "$unit")"
grep -q '^ConfigurationDirectory=lidar-focusd$' "$unit" ||
    fail "--prefix /usr: no ConfigurationDirectory="
[[ -f $work/usr/usr/lib/systemd/system/lidar-focusd.service ]] ||
    fail "--prefix /usr: the unit is not in /usr/lib/systemd/system"

install_into "$work/opt" --prefix /opt/lidar-focus && check_layout "$work/opt"
unit=$(unit_of "$work/opt")
grep -q '^ExecStart=/opt/lidar-focus/sbin/lidar-focusd --config /etc/opt/lidar-focus/lidar-focusd/lidar-focusd.toml$' "$unit" ||
    fail "--prefix /opt/lidar-focus: $(grep '^ExecStart=' "$unit")"
! grep -q '^ConfigurationDirectory=' "$unit" ||
    fail "--prefix /opt/lidar-focus: ConfigurationDirectory= would mean /etc/lidar-focusd"

deep=/srv/station-7/lidar_focus+v1/local
install_into "$work/deep" --prefix "$deep" && check_layout "$work/deep"
grep -q "^ExecStart=$deep/sbin/lidar-focusd --config $deep/etc/lidar-focusd/lidar-focusd.toml$" \
    "$(unit_of "$work/deep")" || fail "--prefix $deep: $(grep '^ExecStart=' "$(unit_of "$work/deep")")"

# An installed configuration is never replaced by a second install.
config=$work/usr/etc/lidar-focusd/lidar-focusd.toml
echo "# the site's own" >> "$config"
install_into "$work/usr" --prefix /usr
grep -q "^# the site's own$" "$config" || fail "a second install replaced the configuration"

# --- 3. ---
if DESTDIR=$work/space "$cmake" --install "$build" --prefix "/opt/lidar focus" > "$work/space.log" 2>&1; then
    fail "cmake --install --prefix '/opt/lidar focus' succeeded"
elif ! grep -q "contains white space" "$work/space.log"; then
    cat "$work/space.log"
    fail "cmake --install --prefix '/opt/lidar focus' failed without saying why"
elif [[ -e $work/space/opt/lidar\ focus/lib/systemd/system/lidar-focusd.service ]]; then
    fail "cmake --install --prefix '/opt/lidar focus' installed a unit before failing"
else
    note "install-time prefix with a space: refused, with the reason"
fi
# Configuring only (no build): the check runs before any target.
if "$cmake" -S "$src" -B "$work/configure" -DLIDAR_BUILD_TESTS=OFF -DLIDAR_BUILD_BENCH=OFF \
    -DLIDAR_BUILD_MANPAGES=OFF "-DCMAKE_INSTALL_PREFIX=/opt/lidar focus" > "$work/configure.log" 2>&1; then
    fail "configuring with CMAKE_INSTALL_PREFIX='/opt/lidar focus' succeeded"
elif ! grep -q "contains white space" "$work/configure.log"; then
    tail -n 20 "$work/configure.log"
    fail "configuring with a prefix with a space failed without saying why"
else
    note "configure-time prefix with a space: refused, with the reason"
fi

((failed)) && exit 1
note "all checks passed"
