#!/usr/bin/env bash
# packaging.deb: the Debian packages as a station installs them (docs/DEPLOYMENT.md, "The
# Debian package"):
#   1. they are built by scripts/build-deb.sh (here, when DEB_DIR has none of this tree:
#      its version and commit); their version is the project's;
#   2. lintian reports no error, and every warning it reports is listed, with its reason, in
#      docs/DEPLOYMENT.md;
#   3. unpacked into a scratch root (dpkg -x), every file is where the unit, the sysusers.d
#      file, the docs and the man pages say (layout.sh); the configuration is a conffile;
#      the maintainer scripts create the user (sysusers) and enable the service without
#      starting it;
#   4. every installed program's --version names the package version and this commit;
#   5. the installed lidar-focusd --check-config accepts the installed configuration, and
#      the installed lidarctl talks to the installed daemon started with --simulate;
#   6. the installed unit passes tests/systemd/verify.sh (systemd-analyze verify, security
#      at most 2.0).
# Exit 0, 1 on a failure, 77 (skipped) when the packaging tools are missing.
#
# Usage: package_test.sh SOURCE_DIR DEB_DIR
set -uo pipefail
src=${1:?usage: package_test.sh SOURCE_DIR DEB_DIR}
debs=${2:?usage: package_test.sh SOURCE_DIR DEB_DIR}
here=$(cd "$(dirname "$0")" && pwd)
failed=0
note() { printf 'packaging.deb: %s\n' "$*"; }
fail() {
    printf 'packaging.deb: FAIL: %s\n' "$*"
    failed=1
}
# shellcheck source-path=SCRIPTDIR source=layout.sh
source "$here/layout.sh"

for tool in dpkg-buildpackage dpkg-deb dpkg-parsechangelog dh lintian; do
    if ! command -v "$tool" > /dev/null; then
        note "SKIP: $tool is not installed (apt-get install dpkg-dev debhelper lintian;" \
            "scripts/install-deps.sh installs them)"
        exit 77
    fi
done

# --- 1. ---
version=$(dpkg-parsechangelog -l "$src/debian/changelog" -S Version)
project=$(sed -n 's/^project(lidar-focus VERSION \([^ )]*\).*/\1/p' "$src/CMakeLists.txt")
[[ $version == "$project" ]] ||
    fail "debian/changelog says $version, CMakeLists.txt project() $project: bump both"
commit=unknown
if git -C "$src" rev-parse --git-dir > /dev/null 2>&1; then
    commit=$(git -C "$src" rev-parse --short=12 HEAD)
    [[ -z $(git -C "$src" status --porcelain --untracked-files=no) ]] || commit+=-dirty
fi
arch=$(dpkg --print-architecture)
main_deb=$debs/lidar-focus_${version}_$arch.deb
tools_deb=$debs/lidar-focus-tools_${version}_$arch.deb
work=$(mktemp -d "${TMPDIR:-/tmp}/lidar-package.XXXXXX") || exit 1
daemon_pid=
cleanup() {
    [[ -n $daemon_pid ]] && kill -KILL "$daemon_pid" 2> /dev/null
    rm -rf "$work"
}
trap cleanup EXIT

# The packages' lidarctl says which commit they were built from.
built_commit() {
    dpkg-deb --fsys-tarfile "$main_deb" | tar -xOf - ./usr/bin/lidarctl > "$work/lidarctl" &&
        chmod +x "$work/lidarctl" && "$work/lidarctl" --version | sed -n 's/.*(git \(.*\))$/\1/p'
}
if [[ ! -f $main_deb || ! -f $tools_deb || $commit == *-dirty || $commit == unknown ||
    $(built_commit) != "$commit" ]]; then
    note "building the packages of $version (git $commit) into $debs"
    "$src/scripts/build-deb.sh" "$debs" || {
        fail "scripts/build-deb.sh failed"
        exit 1
    }
fi
[[ -f $main_deb && -f $tools_deb ]] || {
    fail "no $main_deb and $tools_deb"
    exit 1
}
for deb in "$main_deb" "$tools_deb"; do
    [[ $(dpkg-deb -f "$deb" Version) == "$version" ]] || fail "$deb: Version is not $version"
done

# --- 2. ---
lintian "$debs"/*.changes > "$work/lintian.txt" 2>&1
if grep -q '^E: ' "$work/lintian.txt"; then
    grep '^E: ' "$work/lintian.txt"
    fail "lintian reports errors"
fi
# The justified warnings: docs/DEPLOYMENT.md's "lintian" list, one `tag` per item.
justified=$(sed -n '/^### lintian/,/^#/p' "$src/docs/DEPLOYMENT.md")
while read -r tag; do
    [[ -z $tag ]] && continue
    grep -q -- "\`$tag\`" <<< "$justified" ||
        fail "lintian warns $tag, which docs/DEPLOYMENT.md (### lintian) does not justify"
done < <(sed -n 's/^W: [^:]*: \([^ ]*\).*/\1/p' "$work/lintian.txt" | sort -u)
note "lintian: $(grep -c '^E: ' "$work/lintian.txt") errors, $(grep -c '^W: ' "$work/lintian.txt") warnings"

# --- 3. ---
root=$work/root
if ! dpkg -x "$main_deb" "$root" || ! dpkg -x "$tools_deb" "$root"; then
    fail "dpkg -x failed"
    exit 1
fi
check_layout "$root"
[[ -x $root/usr/sbin/lidar-focusd && -x $root/usr/bin/lidarctl && -x $root/usr/bin/lidar-model ]] ||
    fail "the programs are not in /usr/sbin and /usr/bin"
mkdir -p "$work/control"
dpkg-deb -e "$main_deb" "$work/control"
grep -qx /etc/lidar-focusd/lidar-focusd.toml "$work/control/conffiles" 2> /dev/null ||
    fail "/etc/lidar-focusd/lidar-focusd.toml is not a conffile"
postinst=$work/control/postinst
grep -q 'systemd-sysusers' "$postinst" || fail "postinst does not run systemd-sysusers"
grep -q 'deb-systemd-helper.*enable' "$postinst" || fail "postinst does not enable the service"
! grep -q 'deb-systemd-invoke.*\(start\|restart\)' "$postinst" ||
    fail "postinst starts the service: a fresh install must only enable it"
# The installed configuration is the simulated one.
cmp -s "$root/etc/lidar-focusd/lidar-focusd.toml" "$src/config/examples/sim.toml" ||
    fail "the installed configuration is not config/examples/sim.toml"

# --- 4. ---
for program in sbin/lidar-focusd bin/lidarctl bin/lidar-model bin/lidar-sim-stage \
    bin/lidar-sim-licel; do
    name=${program#*/}
    line=$("$root/usr/$program" --version 2>&1)
    [[ $line == "$name $version (git $commit)" ]] ||
        fail "$name --version says '$line', not '$name $version (git $commit)'"
done

# --- 5. ---
if ! out=$("$root/usr/sbin/lidar-focusd" --check-config "$root/etc/lidar-focusd/lidar-focusd.toml" 2>&1); then
    printf '%s\n' "$out"
    fail "the installed lidar-focusd --check-config rejects the installed configuration"
fi
socket=$work/api.sock
"$root/usr/sbin/lidar-focusd" --simulate --socket "$socket" --state-dir "$work/state" \
    > "$work/daemon.log" 2>&1 &
daemon_pid=$!
for _ in $(seq 300); do
    [[ -S $socket ]] && break
    kill -0 "$daemon_pid" 2> /dev/null || break
    sleep 0.1
done
ctl=("$root/usr/bin/lidarctl" --socket "$socket")
if ! out=$("${ctl[@]}" version 2>&1); then
    printf '%s\n' "$out"
    tail -n 20 "$work/daemon.log"
    fail "the installed lidarctl cannot reach the installed daemon"
elif ! grep -qx "lidar-focusd $version (git $commit) (API [0-9]*)" <<< "$out"; then
    printf '%s\n' "$out"
    fail "lidarctl version does not report the daemon's package version and commit"
else
    note "lidarctl version: $(tr '\n' ';' <<< "$out")"
fi
"${ctl[@]}" --json version | grep -q "\"commit\":\"$commit\"" ||
    fail "version.get does not report the commit $commit"
"${ctl[@]}" status > "$work/status.txt" 2>&1 || {
    cat "$work/status.txt"
    fail "lidarctl status failed"
}
kill -TERM "$daemon_pid"
wait "$daemon_pid"
rc=$?
daemon_pid=
((rc == 0)) || {
    tail -n 20 "$work/daemon.log"
    fail "the installed daemon exited with status $rc on SIGTERM"
}

# --- 6. ---
bash "$src/tests/systemd/verify.sh" --root "$root" || fail "tests/systemd/verify.sh --root"

((failed)) && exit 1
note "all checks passed"
