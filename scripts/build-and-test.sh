#!/usr/bin/env bash
# Installs what is missing, builds the release preset and the Debian packages and runs every
# test, then builds the asan preset (AddressSanitizer and UBSan, in build/asan) and runs its suite too. ctest
# prints the summary of each; the exit status is non-zero if either suite has a failure.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/build.sh
# The Debian packages of this tree (build/deb), which the release suite's packaging.deb
# installs into a scratch root and checks; built here, before the suite, so that the
# package build does not compete with timed tests for the two cores.
status=0
scripts/build-deb.sh || status=1
ctest --preset release --parallel 2 || status=1

cmake --preset asan >/dev/null
cmake --build --preset asan
# The asan run leaves out the focus estimator's acceptance (label "validation",
# tests/CMakeLists.txt): seeded simulations through the model alone, which the release run
# has just checked and which model_tests, tools_tests and the daemon tests already put
# under the sanitizers. It takes about 11 minutes under ASan, longer than the rest of the
# asan suite, and would push the whole script past its time budget on two cores. The
# packaging tests ("packaging") run the packages' own (release) binaries, which the release
# run has checked; the asan tree is built without man pages to install.
ctest --preset asan --parallel 2 --label-exclude 'validation|packaging' || status=1
exit "$status"
