#!/usr/bin/env bash
# The main job: builds everything, then runs it. Until the daemon exists this prints the
# paper's Table 1 beside the exact model, and the Fig. 6 capture-efficiency curve.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/build.sh
echo "== Table 1: critical altitudes (paper's equations beside the exact geometric model)"
build/bin/lidar-model table1
echo
echo "== Fig. 6 scene: capture efficiency and signal strength"
build/bin/lidar-model efficiency --z 10,20,30,50,75,100,150,200,240.8,250,300,450,1000,2000,5000
