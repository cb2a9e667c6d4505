#!/usr/bin/env bash
# Uncertainty of s0 against instrument time, beside the Cramer-Rao bound, from the CSV that
#   build/bin/focus_validation --sweep sweep.csv
# writes:  bench/plot-focus-sweep.sh sweep.csv docs/figures/focus-sigma-vs-time.png
set -euo pipefail
in=${1:?CSV from focus_validation --sweep}
out=${2:-docs/figures/focus-sigma-vs-time.png}
command -v gnuplot >/dev/null || { apt-get install -y -qq gnuplot-nox >/dev/null; }
gnuplot <<GP
set terminal pngcairo size 800,560 font ",11"
set output "$out"
set datafile separator ","
set logscale xy
set key top right
set grid
set xlabel "instrument time per calibration (s, all positions)"
set ylabel "uncertainty of s0 (um)"
set title "Focus calibration, reference scene: measured RMSE against the bound"
plot "$in" every ::1 using 2:3 with linespoints lw 2 title "Cramer-Rao bound", \
     "$in" every ::1 using 2:4 with points pt 7 ps 1.5 title "RMSE of 200 seeded fits", \
     "$in" every ::1 using 2:5 with points pt 6 ps 1.5 title "mean reported sigma"
GP
echo "wrote $out"
