#!/usr/bin/env python3
"""Every test of a build tree carries exactly one tier label: unit, integration or acceptance.

  unit         in-process: no daemon, no subprocess, no socket to another program
  integration  spawns programs, talks over sockets or pseudo-terminals, e2e daemon tests
  acceptance   long soak and validation runs

Other labels (the component: model, daemon, ...; "validation"; "slow" for the heavy
integration tests that the fast preset leaves out) may come on top. The tests are listed
with `ctest --show-only=json-v1` from a scratch directory whose CTestTestfile.cmake includes
the build tree, so that listing them writes nothing into the tree a running ctest uses.

Usage: check_tiers.py CTEST BUILD_DIR
Exit status 0 when every test has one tier, 1 (with the offenders listed) otherwise.
"""

import json
import os
import subprocess
import sys
import tempfile

TIERS = ("unit", "integration", "acceptance")


def labels_of(test):
    for p in test.get("properties", []):
        if p.get("name") == "LABELS":
            return list(p.get("value", []))
    return []


def main(argv):
    if len(argv) != 3:
        print("usage: check_tiers.py CTEST BUILD_DIR", file=sys.stderr)
        return 2
    ctest, build = argv[1], os.path.abspath(argv[2])
    with tempfile.TemporaryDirectory(prefix="lidar-tiers-") as scratch:
        with open(os.path.join(scratch, "CTestTestfile.cmake"), "w", encoding="utf-8") as f:
            f.write('subdirs("%s")\n' % build.replace("\\", "/"))
        run = subprocess.run([ctest, "--test-dir", scratch, "--show-only=json-v1"],
                             capture_output=True, text=True, check=False)
    if run.returncode != 0:
        print(f"ctest --show-only failed ({run.returncode}): {run.stderr}")
        return 1
    tests = json.loads(run.stdout)["tests"]
    problems = []
    for t in tests:
        tiers = [label for label in labels_of(t) if label in TIERS]
        if len(tiers) != 1:
            what = "no tier label" if not tiers else "several tier labels " + ", ".join(tiers)
            problems.append(f"{t['name']}: {what} (labels: {', '.join(labels_of(t)) or 'none'})")
    for p in problems:
        print(p)
    counts = {tier: sum(1 for t in tests if tier in labels_of(t)) for tier in TIERS}
    summary = ", ".join(f"{n} {tier}" for tier, n in counts.items())
    print(("FAIL: " if problems else "ok: ") + f"{len(tests)} tests: {summary}")
    return 1 if problems or not tests else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
