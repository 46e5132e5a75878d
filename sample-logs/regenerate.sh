#!/usr/bin/env bash
# Regenerates the sample logs: the built-in Freiburg-A twin, one training tour under cloudy light
# and test tours on other paths under cloudy, night and sunny light, with the twin's first
# calibration (--profile cold-v1: these logs were rendered with it, and the README's and tests'
# figures are theirs). Run from the repository root:
#   bash sample-logs/regenerate.sh
set -euo pipefail
cargo build --release --quiet
bin=target/release/omniloc
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
render() { # name condition seed path-seed frames
  "$bin" simulate --lab builtin --profile cold-v1 --condition "$2" --seed "$3" --path-seed "$4" --frames "$5" --size 320x240 --quality 80 -o "$work/$1"
  "$bin" ingest "$work/$1" -o "sample-logs/$1.mcap"
}
render train-cloudy cloudy 1 0 200
render test-cloudy cloudy 2 1 60
render test-night night 3 2 60
render test-sunny sunny 4 3 60
ls -l sample-logs/*.mcap
