#!/usr/bin/env bash
# systemd.verify: install the build tree into a scratch root and check what a deployment
# gets (docs/DEPLOYMENT.md):
#   1. cmake --install succeeds and installs the unit, the sysusers.d file and the udev
#      rules;
#   2. systemd-sysusers --dry-run accepts the sysusers.d file;
#   3. the udev rules parse (udevadm verify where it exists, systemd >= 253; otherwise a
#      syntax check of every rule line here) and the Tic rule lists every product id;
#   4. systemd-analyze verify reports nothing about the unit: any line about it, even one
#      that systemd calls "ignoring" (an unknown key, a bad value), fails;
#   5. systemd-analyze security --offline rates the unit's exposure at most 2.0, so that
#      losing a hardening setting fails.
# Exit 0 when all pass, 1 when one fails, 77 (CTest SKIP_RETURN_CODE) when the checks
# that can run passed but the unit's ExecStart binary (the daemon) was not installed, or
# when systemd's tools are missing.
#
# Usage: verify.sh BUILD_DIR [CMAKE]   install BUILD_DIR into a scratch root and check it
#        verify.sh --root ROOT          check what is installed under ROOT (the Debian
#                                       package unpacked there: tests/packaging)
set -uo pipefail

usage="usage: verify.sh BUILD_DIR [CMAKE] | verify.sh --root ROOT"
given_root=
if [[ ${1:-} == --root ]]; then
    given_root=${2:?$usage}
else
    build=${1:?$usage}
    cmake=${2:-cmake}
fi
readonly skip_code=77 max_exposure=20 # systemd-analyze --threshold is exposure x 10
failed=0

note() { printf 'systemd.verify: %s\n' "$*"; }
fail() {
    printf 'systemd.verify: FAIL: %s\n' "$*"
    failed=1
}

for tool in systemd-analyze systemd-sysusers; do
    if ! command -v "$tool" > /dev/null; then
        note "SKIP: $tool is not installed (Debian package systemd)"
        exit $skip_code
    fi
done

work=$(mktemp -d "${TMPDIR:-/tmp}/lidar-systemd-verify.XXXXXX") || exit 1
trap 'rm -rf "$work"' EXIT
root=$work/root

# DESTDIR puts every file at $root/<its path>, where the checks below find it, and leaves
# the paths inside the unit those of the real install.
if [[ -n $given_root ]]; then
    root=$given_root
elif ! DESTDIR=$root "$cmake" --install "$build" > "$work/install.log" 2>&1; then
    cat "$work/install.log"
    fail "cmake --install $build failed (is the tree built?)"
    exit 1
fi

find_one() { find "$root" -type f -path "$1" | head -n 1; }
unit=$(find_one '*/systemd/system/lidar-focusd.service')
sysusers=$(find_one '*/sysusers.d/lidar-focusd.conf')
tic_rules=$(find_one '*/udev/rules.d/60-lidar-focusd-tic.rules')
gpio_rules=$(find_one '*/udev/rules.d/60-lidar-focusd-gpio.rules')
for f in unit sysusers tic_rules gpio_rules; do
    [[ -n ${!f} ]] || fail "no $f file is installed under $root"
done
((failed)) && exit 1
note "installed: ${unit#"$root"}, ${sysusers#"$root"}, ${tic_rules#"$root"}, ${gpio_rules#"$root"}"

# --- 2. sysusers.d ---
# --dry-run only prints what it would create. Parse errors exit non-zero; anything it
# says about a line of the file ("FILE:LINE: ...") fails too.
out=$(systemd-sysusers --dry-run "$sysusers" 2>&1)
rc=$?
if ((rc != 0)) || grep -q -F "$sysusers:" <<< "$out"; then
    printf '%s\n' "$out"
    fail "systemd-sysusers --dry-run rejects ${sysusers#"$root"}"
else
    note "sysusers: ok"
fi

# --- 3. udev rules ---
if command -v udevadm > /dev/null && udevadm verify --help > /dev/null 2>&1; then
    if udevadm verify --no-style "$tic_rules" "$gpio_rules"; then
        note "udev rules: udevadm verify ok"
    else
        fail "udevadm verify rejects the rules"
    fi
else
    note "udev rules: no 'udevadm verify' here (systemd < 253 or no udev package):" \
        "checking the rule syntax with a simpler parser"
fi
# Every rule line is a comma-separated list of KEY[{attr}]OP"value"; the keys are those
# these files may use. Catches typos, a missing quote or comma, == where = was meant.
for rules in "$tic_rules" "$gpio_rules"; do
    bad=$(awk -v name="${rules#"$root"}" '
        /^[ \t]*(#|$)/ { next }
        {
            line = $0
            while (length(line) > 0) {
                if (!match(line, /^[ \t]*(SUBSYSTEM|KERNEL|ENV\{[A-Z_]+\}|ATTRS?\{[A-Za-z_]+\}|DRIVERS?|TAG|GROUP|MODE|OWNER|SYMLINK)(==|!=|=|\+=|-=|:=)"[^"]*"[ \t]*(,|$)/)) {
                    print name ":" FNR ": cannot parse: " line
                    next
                }
                key = substr(line, RSTART, RLENGTH)
                if (key ~ /^[ \t]*(SUBSYSTEM|KERNEL|ENV|ATTRS?|DRIVERS?)[^=!]*(=|\+=|-=|:=)"/ &&
                    key !~ /^[ \t]*ENV/ && key !~ /==|!=/) {
                    print name ":" FNR ": match key assigned with =: " key
                }
                if (key ~ /^[ \t]*(GROUP|MODE|OWNER)(==|!=)/) {
                    print name ":" FNR ": assignment key compared with ==: " key
                }
                line = substr(line, RSTART + RLENGTH)
            }
        }' "$rules")
    if [[ -n $bad ]]; then
        printf '%s\n' "$bad"
        fail "udev rule syntax in ${rules#"$root"}"
    fi
done
# The product ids the Tic driver accepts by default (docs/HARDWARE.md): T825, T834, T500,
# N825, T249, 36v4.
for pid in 00b3 00b5 00bd 00c3 00c9 00cb; do
    grep -v '^[[:space:]]*#' "$tic_rules" | grep -q "ATTR{idProduct}==\"[^\"]*$pid" ||
        fail "60-lidar-focusd-tic.rules does not match the Tic product id $pid"
done
grep -v '^[[:space:]]*#' "$tic_rules" | grep -q 'ATTR{idVendor}=="1ffb"' ||
    fail "60-lidar-focusd-tic.rules does not match the Pololu vendor id 1ffb"
((failed)) || note "udev rules: ok"

# --- 4. systemd-analyze verify ---
# verify checks that ExecStart's binary exists and is executable, on the host's file
# system. It is installed under $root, so the unit is checked as a copy whose ExecStart
# path is prefixed with $root; every other line is the installed unit's.
exec_path=$(sed -n 's/^ExecStart=\([^ ]*\).*/\1/p' "$unit" | head -n 1)
if [[ $exec_path != /* ]]; then
    fail "no absolute ExecStart= in ${unit#"$root"}"
    exit 1
fi
binary=$root$exec_path
missing_binary=0
[[ -x $binary ]] || missing_binary=1
mkdir -p "$work/unit"
checked=$work/unit/lidar-focusd.service
sed "s|^ExecStart=$exec_path|ExecStart=$binary|" "$unit" > "$checked"

# --man=no: the container may have no man pages. --generators=no: generators inspect the
# machine (fstab, kernel command line) and say nothing about this unit. No log colours, so
# that the lines can be matched. User=/Group= are not looked up by verify, so the missing
# lidar-focusd user on a build machine is no warning.
export SYSTEMD_LOG_COLOR=0 SYSTEMD_LOG_LOCATION=0 SYSTEMD_LOG_TIME=0
out=$(systemd-analyze verify --man=no --generators=no "$checked" 2>&1)
rc=$?
ours=()
while IFS= read -r line; do
    [[ -z $line ]] && continue
    if [[ $line == "$checked:"* || $line == lidar-focusd.service:* ]]; then
        if ((missing_binary)) && [[ $line == *"Command $binary is not executable"* ]]; then
            continue # reported below as the reason to skip
        fi
        ours+=("$line")
    else
        # Lines about other units on this machine (e.g. a host unit with a setting this
        # systemd does not know) are not this unit's problem.
        note "accepted (not about lidar-focusd.service): $line"
    fi
done <<< "$out"
if ((${#ours[@]})); then
    printf '  %s\n' "${ours[@]//"$checked"/lidar-focusd.service}"
    fail "systemd-analyze verify reports problems in the unit"
elif ((rc != 0 && !missing_binary)); then
    printf '%s\n' "$out"
    fail "systemd-analyze verify exited with status $rc"
else
    note "unit: systemd-analyze verify ok"
fi

# --- 5. hardening ---
if out=$(systemd-analyze security --offline=yes --man=no --threshold=$max_exposure \
    "$checked" 2>&1); then
    note "unit: $(grep -o 'Overall exposure level.*' <<< "$out")"
else
    grep -E '✗|Overall' <<< "$out" || printf '%s\n' "$out"
    fail "systemd-analyze security: exposure above $((max_exposure / 10)).$((max_exposure % 10))"
fi

((failed)) && exit 1
if ((missing_binary)); then
    note "SKIP: the unit's ExecStart binary $exec_path was not installed (no" \
        "lidar-focusd target yet, or it lacks install(TARGETS)): everything else passed," \
        "but verify's check of ExecStart could not run"
    exit $skip_code
fi
note "all checks passed"
exit 0
