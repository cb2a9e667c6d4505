#!/usr/bin/env bash
# Builds the Debian packages lidar-focus and lidar-focus-tools (debian/) with
# dpkg-buildpackage -us -uc -b, from a copy of this tree, and checks them with lintian.
# The packages, .buildinfo and .changes land in OUT_DIR (default build/deb); lintian's
# report in OUT_DIR/lintian.txt. See docs/DEPLOYMENT.md, "The Debian package".
#
# The copy holds the files git tracks, as they are in the working tree (and new files git
# does not ignore), plus uPlot as scripts/install-deps.sh installed it from
# web/package-lock.json: the package is built from what is checked out, never from
# build products, and the tree itself gets no debian/ build output. The commit the
# programs report is this tree's (with "-dirty" for uncommitted changes to tracked files).
#
# Usage: scripts/build-deb.sh [OUT_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
src=$(pwd)
out=$(realpath -m "${1:-build/deb}")

for tool in dpkg-buildpackage dh dpkg-checkbuilddeps; do
    if ! command -v "$tool" > /dev/null; then
        echo "build-deb: $tool is missing: apt-get install dpkg-dev debhelper (scripts/install-deps.sh does)" >&2
        exit 1
    fi
done
if [[ ! -f web/node_modules/uplot/dist/uPlot.iife.min.js ]]; then
    echo "build-deb: web/node_modules/uplot is missing: run scripts/install-deps.sh (npm ci)" >&2
    exit 1
fi

commit=unknown
if git -C "$src" rev-parse --git-dir > /dev/null 2>&1; then
    commit=$(git -C "$src" rev-parse --short=12 HEAD)
    [[ -z $(git -C "$src" status --porcelain --untracked-files=no) ]] || commit+=-dirty
fi
version=$(dpkg-parsechangelog -l debian/changelog -S Version)

# OUT_DIR is emptied first: only a directory that holds nothing but what this script writes
# (or nothing), never the tree, a place above it, or anyone's other files.
case "$src/" in
    "$out"/*) echo "build-deb: OUT_DIR $out holds the source tree" >&2 && exit 1 ;;
esac
if [[ -e $out ]]; then
    [[ -d $out ]] || { echo "build-deb: OUT_DIR $out is not a directory" >&2 && exit 1; }
    for entry in "${out%/}"/* "${out%/}"/.[!.]*; do
        [[ -e $entry ]] || continue
        case ${entry##*/} in
            lidar-focus*.deb | lidar-focus*.buildinfo | lidar-focus*.changes | build.log | lintian.txt | src) ;;
            *)
                echo "build-deb: OUT_DIR $out holds $entry, which this script did not write;" \
                    "choose another OUT_DIR" >&2
                exit 1
                ;;
        esac
    done
fi
rm -rf "$out"
mkdir -p "$out"
tree=$out/src/lidar-focus-$version
mkdir -p "$tree"
if [[ $commit != unknown ]]; then
    git -C "$src" ls-files -z --cached --others --exclude-standard |
        while IFS= read -r -d '' f; do [[ -e $f || -L $f ]] && printf '%s\0' "$f"; done |
        tar --null -T - -cf - | tar -xf - -C "$tree"
else
    tar --exclude=./build --exclude='./obj-*' -cf - . | tar -xf - -C "$tree"
fi
mkdir -p "$tree/web/node_modules"
cp -a web/node_modules/uplot "$tree/web/node_modules/"

echo "build-deb: building lidar-focus $version (git $commit) in $tree"
(
    cd "$tree"
    export LIDAR_GIT_COMMIT=$commit
    DEB_BUILD_OPTIONS="parallel=$(nproc) ${DEB_BUILD_OPTIONS:-}"
    export DEB_BUILD_OPTIONS
    dpkg-buildpackage -us -uc -b
) > "$out/build.log" 2>&1 || {
    tail -n 60 "$out/build.log"
    echo "build-deb: dpkg-buildpackage failed; the whole log is $out/build.log" >&2
    exit 1
}
mv "$out"/src/*.deb "$out"/src/*.buildinfo "$out"/src/*.changes "$out"/
rm -rf "$out/src"
ls -1 "$out"/*.deb

if command -v lintian > /dev/null; then
    # Errors fail the build; the warnings the package has are listed, each with its reason,
    # in docs/DEPLOYMENT.md (tests/packaging checks that list).
    if ! lintian --fail-on error "$out"/*.changes > "$out/lintian.txt" 2>&1; then
        cat "$out/lintian.txt"
        echo "build-deb: lintian reports errors" >&2
        exit 1
    fi
    echo "build-deb: lintian: $(grep -c '^E: ' "$out/lintian.txt") errors," \
        "$(grep -c '^W: ' "$out/lintian.txt") warnings ($out/lintian.txt)"
else
    echo "build-deb: lintian is not installed; the packages were not checked" >&2
fi
