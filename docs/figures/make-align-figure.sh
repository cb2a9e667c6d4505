#!/usr/bin/env bash
# The lateral-alignment figure of docs/CALIBRATION.md: near-range capture against the fiber
# stage's x position through a decentred fiber, simulated data and the model at the offset
# fitted from a lateral scan. Run after a build:
#   docs/figures/make-align-figure.sh
set -euo pipefail
top=$(cd "$(dirname "$0")/../.." && pwd)
cd "$top"
command -v gnuplot >/dev/null || { apt-get install -y -qq gnuplot-nox >/dev/null; }
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
data=${1:-}
if [ -z "$data" ]; then
    build/bin/align_validation --trials 10 --figure "$tmp/align.dat" > /dev/null
    data="$tmp/align.dat"
fi
gnuplot <<GP
set terminal pngcairo size 900,560 font ",11"
set output "docs/figures/align-capture-vs-x.png"
set title "Lateral scan through a fiber decentred by (200, -100) um (q = 2 mm, 40 000 shots)"
set xlabel "fiber stage x (um)"
set ylabel "net counts at 150-600 m, relative"
set grid
set key left top
set datafile missing "nan"
plot "$data" using 1:3 with lines lw 2 title "model at the fitted offset", \
     "$data" using 1:2 with points pt 7 ps 1.4 title "simulated data (Poisson)"
GP
echo "wrote docs/figures/align-capture-vs-x.png"
