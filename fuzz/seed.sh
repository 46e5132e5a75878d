#!/usr/bin/env bash
# Seeds the fuzz corpora from a tiny rendered sequence (run from the repository root after
# `cargo build --release`): one valid input per target, small enough for libFuzzer to mutate.
set -euo pipefail
bin=target/release/omniloc
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
"$bin" simulate --frames 30 --size 64x64 --quality 50 --seed 1 -o "$work/seq" >/dev/null
"$bin" ingest "$work/seq" -o "$work/seq.mcap" >/dev/null
"$bin" describe "$work/seq.mcap" -o "$work/desc.mcap" >/dev/null
"$bin" map build "$work/desc.mcap" --thin 0 -o "$work/map.omap" >/dev/null
c=fuzz/corpus
mkdir -p $c/image_name $c/places_lst $c/odom_tdf $c/calibration $c/log $c/map
ls "$work/seq/omni_cam" | grep jpeg | head -3 | while read -r n; do printf '%s' "$n" > "$c/image_name/$n"; done
cp "$work/seq/localization/places.lst" $c/places_lst/seed
cp "$work/seq/odom_scans/odom.tdf" $c/odom_tdf/seed
cp "$work/seq/omni_cam/omni_calib.json" $c/calibration/seed
cp "$work/seq.mcap" $c/log/images.mcap
cp "$work/desc.mcap" $c/log/descriptors.mcap
cp "$work/map.omap" $c/map/seed.omap
ls -l $c/*
