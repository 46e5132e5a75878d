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
mkdir -p $c/image_name $c/places_lst $c/odom_tdf $c/calibration $c/log $c/map $c/jpeg
ls "$work/seq/omni_cam" | grep jpeg | head -3 | while read -r n; do printf '%s' "$n" > "$c/image_name/$n"; done
cp "$work/seq/localization/places.lst" $c/places_lst/seed
ls "$work/seq/omni_cam" | grep jpeg | head -2 | while read -r n; do cp "$work/seq/omni_cam/$n" "$c/jpeg/$n"; done
"$bin" simulate --frames 2 --size 64x64 --quality 50 --seed 1 --grey -o "$work/grey" >/dev/null
ls "$work/grey/omni_cam" | grep jpeg | head -1 | while read -r n; do cp "$work/grey/omni_cam/$n" "$c/jpeg/grey-$n"; done
cp "$work/seq/odom_scans/odom.tdf" $c/odom_tdf/seed
cp "$work/seq/omni_cam/omni_calib.json" $c/calibration/seed
cp "$work/seq.mcap" $c/log/images.mcap
cp "$work/desc.mcap" $c/log/descriptors.mcap
cp "$work/map.omap" $c/map/seed.omap

# The readers of other tools' files, seeded from files those tools wrote: rosbags (rosbag2 MCAP
# and SQLite, ROS 1), ROS's own ROS 1 library (bz2- and lz4-compressed bags; Debian's
# python3-rosbag), mcap-ros2-support and the Foxglove SDK (protobuf and JSON messages). PYTHON is
# an interpreter with rosbags, mcap, mcap_ros2, foxglove and numpy (.ci/run's venv has them).
python=${PYTHON:-python3}
"$python" scripts/twin_to_bags.py "$work/seq" "$work/bags" >/dev/null
mkdir -p $c/ros1_bag $c/rosbag2_metadata $c/rosbag2_sqlite $c/messages $c/floor_plan \
  $c/equirect_calibration $c/pose_table fuzz/storage
cp "$work/bags/ros1.bag" $c/ros1_bag/rosbags.bag
if /usr/bin/python3 -c "import rosbag" 2>/dev/null; then
  for compression in bz2 lz4; do
    /usr/bin/python3 - "$work/bags/ros1.bag" "$c/ros1_bag/rosbag-$compression.bag" "$compression" <<'PY'
import sys, rosbag
with rosbag.Bag(sys.argv[1]) as src, rosbag.Bag(sys.argv[2], "w", compression=sys.argv[3]) as out:
    for topic, msg, t in src.read_messages(raw=True):
        out.write(topic, msg, t, raw=True)
PY
  done
else
  echo "no ROS 1 library (apt-get install python3-rosbag): the bz2 and lz4 bag seeds are left out"
fi
cp "$work/bags/ros2-mcap/metadata.yaml" $c/rosbag2_metadata/mcap.yaml
cp "$work/bags/ros2-sqlite/metadata.yaml" $c/rosbag2_metadata/sqlite.yaml
cp "$work/bags/ros2-sqlite/"*.db3 $c/rosbag2_sqlite/rosbags.db3
# The good storage files a fuzzed metadata.yaml may name (committed: the target needs them).
cp "$work/bags/ros2-sqlite/"*.db3 fuzz/storage/bag_0.db3
cp "$work/bags/ros2-mcap/"*.mcap fuzz/storage/bag_0.mcap
# One message a file: the first byte picks the kind (the order of messages.rs's KINDS) and the
# encoding (0 CDR, 1 ROS 1, 2 protobuf, 3 JSON), as the target reads it.
"$python" - "$work/bags" $c/messages <<'PY'
import sys
from pathlib import Path
from mcap.reader import make_reader
kinds = ["sensor_msgs/msg/CompressedImage", "sensor_msgs/msg/Image", "nav_msgs/msg/Odometry",
         "geometry_msgs/msg/PoseStamped", "geometry_msgs/msg/PoseWithCovarianceStamped",
         "tf2_msgs/msg/TFMessage", "foxglove.CompressedImage", "foxglove.RawImage",
         "foxglove.PoseInFrame", "foxglove.PosesInFrame", "foxglove.FrameTransforms"]
encodings = {"cdr": 0, "ros1": 1, "protobuf": 2, "json": 3}
bags, out = Path(sys.argv[1]), Path(sys.argv[2])
seen = set()
for name in ["ros2-direct.mcap", "foxglove-protobuf.mcap", "foxglove-json.mcap"]:
    with open(bags / name, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            if schema is None or schema.name not in kinds:
                continue
            key = (schema.name, channel.message_encoding)
            if key in seen:
                continue
            seen.add(key)
            pick = kinds.index(schema.name) + 11 * encodings[channel.message_encoding]
            (out / f"{name}-{schema.name.replace('/', '_')}").write_bytes(bytes([pick]) + message.data)
from rosbags.rosbag1 import Reader
with Reader(bags / "ros1.bag") as reader:
    for connection, _, raw in reader.messages():
        t = connection.msgtype
        if t in kinds and (t, "ros1") not in seen:
            seen.add((t, "ros1"))
            (out / f"ros1-{t.replace('/', '_')}").write_bytes(bytes([kinds.index(t) + 11]) + raw)
print(f"{len(seen)} message seeds")
PY
"$bin" rooms --lab builtin -o $c/floor_plan/builtin.geojson >/dev/null
"$bin" simulate --frames 2 --size 128x64 --camera equirect -o "$work/equirect" >/dev/null
cp "$work/equirect/omni_cam/omni_calib.json" $c/equirect_calibration/equirect.json
cp "$work/seq/omni_cam/omni_calib.json" $c/equirect_calibration/mirror.json
"$python" - $c/pose_table/python-csv.csv <<'PY'
import csv, sys
with open(sys.argv[1], "w", newline="") as f:
    w = csv.writer(f)
    w.writerow(["image", "time", "x", "y", "heading_deg", "room"])
    w.writerow(["img_0001.jpg", 1699999999.25, 1.5, -2.0, 90.0, "kitchen, north"])
    w.writerow(["img_0002.jpg", 1699999999.5, 1.7, -2.0, 91.5, "hall"])
PY
printf '# time tx ty tz qx qy qz qw\n1699999999.25 1.5 -2.0 0 0 0 0.7071 0.7071\n1699999999.5 1.7 -2.0 0 0 0 0.7 0.714\n' > $c/pose_table/tum.txt
ls -l $c/*
