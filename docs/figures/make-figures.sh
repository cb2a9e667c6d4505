#!/usr/bin/env bash
# Reproduces the paper's Figs. 6-9 with the exact model (build/bin/lidar-model) and plots
# them with gnuplot into docs/figures/*.png. Run from anywhere after a build:
#   docs/figures/make-figures.sh
set -euo pipefail
top=$(cd "$(dirname "$0")/../.." && pwd)
cd "$top"
command -v gnuplot >/dev/null || { apt-get install -y -qq gnuplot-nox >/dev/null; }
model=build/bin/lidar-model
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
# 400 log-spaced altitudes from 1.5 m to 10 km.
z=$(awk 'BEGIN { for (i = 0; i < 400; i++) printf "%s%.6g", (i ? "," : ""), 1.5 * exp(log(10000 / 1.5) * i / 399) }')

"$model" efficiency --z-m "$z" > "$tmp/fig6.csv"                     # q = 2240 um
"$model" efficiency --z-m "$z" --q-um 0 > "$tmp/q0.csv"
"$model" efficiency --z-m "$z" --method blur > "$tmp/blur.csv"
for d in 0.5e-3 1e-3 2e-3; do
    "$model" efficiency --z-m "$z" --q-um 0 --core-diameter-m "$d" > "$tmp/df_$d.csv"
done
# Monte Carlo at the paper's 2e7 rays, at a few altitudes, for the cross-check marks.
"$model" efficiency --method mc --z-m 5,10,20,30,50,75,100,150,200,240,300 > "$tmp/mc.csv"

gnuplot <<GP
set datafile separator ","
set terminal pngcairo size 900,600 font ",11"
set logscale x
set grid
set key left top
set xlabel "altitude z (m)"

set output "docs/figures/fig6.png"
set title "Fig. 6: 1-mm fiber at q = 2.24 mm, D = 40 cm, f = 100 cm (exact model; dots: ray trace, 2e7 rays)"
set ylabel "capture efficiency eta, signal strength S"
set logscale y
set yrange [1e-4:20]
plot "$tmp/fig6.csv" skip 1 using 1:2 with lines lw 2 title "eta (exact)", \
     "$tmp/fig6.csv" skip 1 using 1:3 with lines lw 2 title "S = eta (1000 m/z)^2", \
     "$tmp/mc.csv" skip 1 using 1:2 with points pt 7 title "eta (ray trace)", \
     "$tmp/blur.csv" skip 1 using 1:2 with lines dt 2 title "eta, Eq. (33) blur disk"

set output "docs/figures/fig7.png"
set title "Fig. 7: signal strength, 1-mm fiber at the maximum-capture position and at the infinity focus"
set ylabel "signal strength S"
set yrange [1e-2:20]
plot "$tmp/fig6.csv" skip 1 using 1:3 with lines lw 2 title "q = 2.24 mm", \
     "$tmp/q0.csv" skip 1 using 1:3 with lines lw 2 title "q = 0 (infinity focus)"

set output "docs/figures/fig8.png"
set title "Fig. 8: capture efficiency of 0.5-, 1.0- and 2.0-mm fibers at the infinity focus"
set ylabel "capture efficiency eta"
set yrange [1e-5:1.5]
plot "$tmp/df_0.5e-3.csv" skip 1 using 1:2 with lines lw 2 title "0.5 mm", \
     "$tmp/df_1e-3.csv" skip 1 using 1:2 with lines lw 2 title "1.0 mm", \
     "$tmp/df_2e-3.csv" skip 1 using 1:2 with lines lw 2 title "2.0 mm"

set output "docs/figures/fig9.png"
set title "Fig. 9: signal strength of 0.5-, 1.0- and 2.0-mm fibers at the infinity focus"
set ylabel "signal strength S"
set yrange [1e-3:50]
plot "$tmp/df_0.5e-3.csv" skip 1 using 1:3 with lines lw 2 title "0.5 mm", \
     "$tmp/df_1e-3.csv" skip 1 using 1:3 with lines lw 2 title "1.0 mm", \
     "$tmp/df_2e-3.csv" skip 1 using 1:3 with lines lw 2 title "2.0 mm"
GP
echo "wrote docs/figures/fig6.png .. fig9.png"
