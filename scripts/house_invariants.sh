#!/usr/bin/env bash
# What a refactor must not change (issue 37): the demo's table, the maps' bytes and the sample
# logs' estimates, as one sha256 a file. Run it before and after and diff the two listings:
#   scripts/house_invariants.sh target/release/omniloc /tmp/before > before.txt
set -euo pipefail
bin=$(realpath "$1")
out=$2
logs=$(realpath "$(dirname "$0")/../sample-logs")
mkdir -p "$out"
cd "$out"
q() { "$bin" "$@" >/dev/null 2>&1; }
q map build "$logs/train-cloudy.mcap" -o default.omap
q map build "$logs/train-cloudy.mcap" -o gist-svm.omap --descriptor gist --rough svm --no-panoramas
q map build "$logs/train-cloudy.mcap" -o spectral-nb.omap --zones spectral:auto --rough nb --no-panoramas
q map build "$logs/train-cloudy.mcap" -o regression.omap --fine regression --rough mlp --thin 0
q map build "$logs/train-cloudy.mcap" -o rf-augment.omap --rough rf --augment rotation,dark:2 --augment-classifier --no-panoramas
"$bin" map info default.omap > default.info 2>&1
"$bin" map info gist-svm.omap > gist-svm.info 2>&1
for light in cloudy night sunny; do
  t="$logs/test-$light.mcap"
  q localize default.omap "$t" -o "est-$light.mcap" --json "est-$light.json" --csv "est-$light.csv"
  q localize default.omap "$t" -o "track-$light.mcap" --track --csv "track-$light.csv"
  q localize gist-svm.omap "$t" -o "gist-$light.mcap" --format ros2 --csv "gist-$light.csv"
  q localize spectral-nb.omap "$t" -o "spectral-$light.mcap" --csv "spectral-$light.csv"
  q localize regression.omap "$t" -o "regression-$light.mcap" --csv "regression-$light.csv"
  q localize rf-augment.omap "$t" -o "rf-$light.mcap" --csv "rf-$light.csv"
  for m in global-nn nearest-representative visual-compass; do
    q localize default.omap "$t" -o "$m-$light.mcap" --method "$m" --csv "$m-$light.csv" --limit 40
  done
  for s in exact graph; do
    q localize default.omap "$t" -o "search-$s-$light.mcap" --search "$s" --method global-nn --csv "search-$s-$light.csv"
  done
done
"$bin" report est-*.mcap 2>&1 | grep -v "ms per image" > report.untimed
cp default.omap updated.omap
SOURCE_DATE_EPOCH=1700000000 q map update updated.omap "$logs/test-night.mcap" -o updated.omap
"$bin" demo --logs "$logs" > demo.txt 2>&1
# The demo's timings (ms/image, x compass, the time it took) move from run to run; the rest does not.
grep -v -E '^wrote ' demo.txt | awk '/^(cloudy|night|sunny) / {$7 = "-"; $8 = "-"} {print}' > demo.table
rm -f demo.txt demo.rrd
# The estimates carry each image's time (the CSV's us_total, the JSON's ms breakdown, the logs'
# timing fields): the invariant is every other column.
for f in *.csv; do
  awk -F, 'NR == 1 { for (i = 1; i <= NF; i++) if ($i == "us_total") c = i } { $c = ""; print }' OFS=, "$f" > "$f.untimed"
done
python3 -c '
import json, sys
def strip(v):
    if isinstance(v, dict):
        return {k: strip(x) for k, x in v.items() if k not in ("timings", "ms_per_image", "timing_ms")}
    if isinstance(v, list):
        return [strip(x) for x in v]
    return v
for f in sys.argv[1:]:
    json.dump(strip(json.load(open(f))), open(f + ".untimed", "w"), sort_keys=True)
' *.json
sha256sum -- *.omap *.untimed *.info demo.table demo.svg
