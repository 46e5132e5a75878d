#!/usr/bin/env bash
# The mirror against a 360-degree camera on the same world and poses (docs/recordings.md): a 400-frame
# cloudy training tour and 100-frame test tours per light, default map, single image and tracked.
# Usage: bash scripts/compare_cameras.sh [WORK_DIR]   (after cargo build --release)
set -e
B=${OMNILOC:-target/release/omniloc}; B=$(realpath "$B")
mkdir -p "${1:-/tmp/cameras}"; cd "${1:-/tmp/cameras}"
for cam in omni equirect; do
  size=640x480; [ $cam = equirect ] && size=640x320
  r() { $B simulate --lab builtin --camera $cam --condition $2 --seed $3 --path-seed $4 --frames $5 --size $size -o $cam-$1 --force > /dev/null; $B ingest $cam-$1 -o $cam-$1.mcap > /dev/null; }
  r train cloudy 1 0 400; r cloudy cloudy 2 1 100; r night night 3 2 100; r sunny sunny 4 3 100
  $B map build $cam-train.mcap -o $cam.omap > /dev/null
  for t in cloudy night sunny; do
    $B localize $cam.omap $cam-$t.mcap -o $cam-$t-est.mcap --track --json $cam-$t.json > /dev/null
    python3 -c "import json;v=json.load(open('$cam-$t.json'));print('$cam $t single %.1f tracked %.1f median %.0f cm tracked median %.0f cm' % (v['single_image']['hit_ratio'], v['hit_ratio'], v['single_image']['median_error_cm'], v['median_error_cm']))"
  done
done
