#!/usr/bin/env bash
# Regenerates docs/figures/accuracy-*.png and docs/figures/accuracy.txt: where
# ET1, ET2, UT, CKF and GH disagree with a Monte Carlo reference on the
# paper's set-up (docs/accuracy.md). Needs gnuplot (Debian's gnuplot-nox).
#   scripts/accuracy-figures.sh [path/to/efeplan-accuracy] [samples per point]
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${1:-build/release/tools/efeplan-accuracy}
per_point=${2:-2000}
data=$(mktemp -d)
trap 'rm -rf "$data"' EXIT
"$bin" "$data" "$per_point" | tee docs/figures/accuracy.txt
out=docs/figures
names=$(ls "$data"/error-S1-*.csv | sed 's/.*error-S1-//; s/\.csv$//' | tr '\n' ' ')
for s in 1 0.05; do
  gnuplot <<GP
set terminal pngcairo size 1800,420 font "DejaVu Sans,11"
set output "$out/accuracy-map-S$s.png"
set multiplot layout 1,5 title "KL(reference || approximation) on p(y), log10, belief N([x1, x2, 0, 0], $s I), range-bearing station at the origin, R = 1e-6 I (reference: $per_point draws per point, the same at every point)"
set size ratio -1
set xrange [-1.5:1.5]; set yrange [-0.8:2.2]
set cbrange [-4:2]
set palette defined (0 "#ffffcc", 1 "#a1dab4", 2 "#41b6c4", 3 "#2c7fb8", 4 "#253494")
set view map
unset key
do for [a in "$names"] {
  set title a
  splot "$data/error-S$s-".a.".csv" using 1:2:(\$3 > 0 ? log10(\$3) : 1/0) with pm3d, \
        "<echo 0 0 0" using 1:2:3 with points pt 7 ps 1.5 lc rgb "red"
}
unset multiplot
GP
done
cols=$(head -1 "$data/ambiguity-S0.05.csv" | sed 's/^# //')
gnuplot <<GP
set terminal pngcairo size 900,520 font "DejaVu Sans,11"
set output "$out/accuracy-ambiguity.png"
set title "Ambiguity along x1 = 0.05 at S = 0.05 I (reference: moment-matched joint, 2x10^5 draws)"
set xlabel "x2 (the station is at the origin)"
set ylabel "ambiguity (nats)"
set grid
set key top right
n = words("$cols")
plot for [i=2:n] "$data/ambiguity-S0.05.csv" using 1:i with lines lw (i == 2 ? 4 : 2) title word("$cols", i)
GP
