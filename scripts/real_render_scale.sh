#!/usr/bin/env bash
# Search at scale on real renders (docs/measurements.md, "Maps that grow and search at scale"
# and "Real renders thinned as a map is by default"):
# the twin of COLD Freiburg grown around the three real Freiburg trajectories in ../shared/cold,
# each rendered once (cloudy), a map of all their frames unthinned (5,841 images, 13 room zones),
# queried by 200 frames of a night tour along the second path, and tiled above its own size.
# Usage: bash scripts/real_render_scale.sh [WORK_DIR] [COLD_DIR]   (after cargo build --release)
set -e
B=${OMNILOC:-target/release/omniloc}; B=$(realpath "$B")
C=$(realpath "${2:-../shared/cold}")/freiburg
mkdir -p "${1:-/tmp/real-scale}"; cd "${1:-/tmp/real-scale}"
t() { echo "--trajectory $C/seq$1_cloudy1/localization/places.lst"; }
for s in 1 2 3; do
  # The rendered path is the first trajectory's; the world is grown around all of them.
  $B simulate $(t $s) $(t 1) $(t 2) $(t 3) --seed $s -o seq$s --force > /dev/null
  $B ingest seq$s -o seq$s.mcap > /dev/null && rm -rf seq$s
done
$B simulate $(t 2) $(t 1) $(t 3) --condition night --seed 9 --frames 300 -o night --force > /dev/null
$B ingest night -o night.mcap > /dev/null && rm -rf night
$B map build seq1.mcap seq2.mcap seq3.mcap --thin 0 -o real.omap
$B bench --scale 5841,58410,584100 --scale-map real.omap --test night.mcap
# The same renders thinned as a map is by default (678 images, 13 zones), tiled to 678,000
# with other places and with near twins; then the graph on the 67,800-image tiles.
$B map build seq1.mcap seq2.mcap seq3.mcap -o thin.omap
for c in permuted perturbed; do
  $B bench --scale 678,6780,67800,678000 --scale-copies $c --scale-map thin.omap --test night.mcap --scale-queries 200
done
$B bench --scale 67800 --scale-graph --scale-copies permuted --scale-map thin.omap --test night.mcap --scale-queries 200
