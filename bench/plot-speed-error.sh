#!/usr/bin/env bash
# Speed-against-error plot of the capture-efficiency methods from a model_bench JSON file:
#   bench/plot-speed-error.sh bench.json docs/figures/speed-error.png
# Uses the medians of repeated runs (--benchmark_repetitions) where present.
set -euo pipefail
in=${1:?model_bench JSON output}
out=${2:-docs/figures/speed-error.png}
command -v gnuplot >/dev/null || { apt-get install -y -qq gnuplot-nox >/dev/null; }
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
python3 - "$in" "$tmp" <<'PY'
import json, sys
data = json.load(open(sys.argv[1]))
rows = {}
for b in data["benchmarks"]:
    if b.get("run_type") == "aggregate" and b.get("aggregate_name") != "median":
        continue
    name = b.get("run_name", b["name"])
    parts = name.split("/")
    kind, scene = parts[0], parts[1] if len(parts) > 1 else "0"
    if kind not in ("BM_Exact", "BM_MonteCarlo", "BM_BlurDisk"):
        continue
    # per_altitude is a rate counter inverted: seconds of CPU per altitude.
    t_us = b["per_altitude"] * 1e6
    err = max(b["max_abs_error"], 1e-17)
    label = {"BM_Exact": "exact", "BM_MonteCarlo": "mc", "BM_BlurDisk": "blur"}[kind]
    scene_name = "aligned" if scene == "0" else "misaligned"
    rows.setdefault((label, scene_name), []).append((t_us, err))
for (label, scene), pts in rows.items():
    with open(f"{sys.argv[2]}/{label}_{scene}.dat", "w") as f:
        for t, e in sorted(pts):
            f.write(f"{t} {e}\n")
PY
gnuplot <<GP
set terminal pngcairo size 900,600 font ",11"
set output "$out"
set logscale xy
set grid
set format y "10^{%L}"
set format x "10^{%L}"
set xlabel "CPU time per altitude (microseconds)"
set ylabel "worst |eta - reference| over 16 near-field altitudes"
set title "Capture efficiency: speed against error (Fig. 6 scene and a misaligned scene)"
set key outside right
plot "$tmp/exact_aligned.dat" with linespoints lw 2 pt 7 title "exact, aligned (tol 1e-3..1e-12)", \
     "$tmp/exact_misaligned.dat" with linespoints lw 2 pt 7 title "exact, misaligned", \
     "$tmp/mc_aligned.dat" with linespoints lw 2 pt 5 title "ray trace, aligned (1e3..2e7 rays)", \
     "$tmp/mc_misaligned.dat" with linespoints lw 2 pt 5 title "ray trace, misaligned", \
     "$tmp/blur_aligned.dat" with points pt 9 ps 2 title "blur disk Eq. (33), aligned", \
     "$tmp/blur_misaligned.dat" with points pt 9 ps 2 title "blur disk, misaligned"
GP
echo "wrote $out"
