#!/usr/bin/env bash
# Regenerates docs/figures/*.png from the release build: the kouw2024
# experiment with plain and wrapped bearings, and the Figure 2 landscape.
# Needs gnuplot (Debian's gnuplot-nox).
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${1:-build/release/tools/efeplan-figures}
data=$(mktemp -d)
trap 'rm -rf "$data"' EXIT
"$bin" "$data" | tee docs/figures/figures.txt
out=docs/figures
for tag in plain wrapped; do
  gnuplot <<GP
set terminal pngcairo size 1500,520 font "DejaVu Sans,11"
set output "$out/experiment-$tag.png"
set multiplot layout 1,3 title "kouw2024, 100 repetitions, bearing risk: $tag (thin: repetitions, thick: mean true position, dashed: mean estimate)"
set size ratio -1
set xrange [-2.2:2.2]; set yrange [-1.4:2.3]
set grid
set key bottom left
do for [a in "EFE1 EFE2 EFER"] {
  set title a
  plot "$data/experiment-$tag-".a."-trials.csv" using 1:2 with lines lc rgb "#88aaaaaa" lw 0.5 notitle, \
       "$data/experiment-$tag-".a."-mean.csv" using 2:3 with lines lc rgb "#1f77b4" lw 3 title "mean", \
       "$data/experiment-$tag-".a."-mean.csv" using 6:7 with lines dt 2 lc rgb "#d62728" lw 2 title "estimate", \
       "<echo 0 0" using 1:2 with points pt 7 ps 2 lc rgb "black" title "station", \
       "<echo 0 -1" using 1:2 with points pt 5 ps 1.5 lc rgb "#2ca02c" title "start", \
       "<echo 0 1" using 1:2 with points pt 9 ps 2 lc rgb "#d62728" title "goal"
}
unset multiplot
GP
done
for tag in plain wrapped; do
  gnuplot <<GP
set terminal pngcairo size 1600,460 font "DejaVu Sans,11"
set output "$out/landscape-$tag.png"
set multiplot layout 1,4 title "Figure 2 ($tag bearing): value over the plane at S_t = I, R = 1e-6 I, S* = 0.5 I (colour clipped to [-12, 12]; x: minimiser)"
set size ratio -1
set xrange [-1.5:1.5]; set yrange [-0.8:2.2]
set cbrange [-12:12]
set palette defined (0 "#2c7bb6", 0.5 "#ffffbf", 1 "#d7191c")
unset key
do for [a in "EFE1 EFER EFE2 EFEU"] {
  set title a
  plot "$data/landscape-$tag-".a.".csv" using 1:2:(\$3 > 12 ? 12 : (\$3 < -12 ? -12 : \$3)) with image, \
       "$data/landscape-$tag-".a."-min.csv" using 1:2 with points pt 2 ps 3 lw 3 lc rgb "white", \
       "<echo 0 0" using 1:2 with points pt 7 ps 1.5 lc rgb "black"
}
unset multiplot
GP
done
# The experiment with a keep-out disk of radius 0.3 at the station.
kbin=${2:-$(dirname "$bin")/efeplan-keep-out-report}
"$kbin" "$data" 100 | tee docs/figures/keep-out.txt
gnuplot <<GP
set terminal pngcairo size 1500,1000 font "DejaVu Sans,11"
set output "$out/keep-out.png"
set multiplot layout 2,3 title "kouw2024, 100 repetitions: without (top) and with (bottom) a keep-out disk r = 0.3 at the station, P <= 0.05 per planned step"
set size ratio -1
set xrange [-2.2:2.2]; set yrange [-2.4:2.3]
set grid
set key bottom left
set object 1 circle at 0,0 size 0.3 fc rgb "#b42318" fs transparent solid 0.15 border lc rgb "#b42318" front
do for [w in "free keepout"] {
  do for [a in "EFE1 EFER EFE2"] {
    set title a.(w eq "free" ? "" : ", keep-out")
    plot "$data/".w."-".a."-trials.csv" using 1:2 with lines lc rgb "#88aaaaaa" lw 0.5 notitle, \
         "$data/".w."-".a."-mean.csv" using 2:3 with lines lc rgb "#1f77b4" lw 3 title "mean", \
         "<echo 0 0" using 1:2 with points pt 7 ps 1.5 lc rgb "black" title "station", \
         "<echo 0 1" using 1:2 with points pt 9 ps 2 lc rgb "#d62728" title "goal"
  }
}
unset multiplot
GP
echo "figures written to $out"
