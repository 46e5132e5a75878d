"""Load a map, localize the sample night tour, plot the estimates: the README's Python example.

    python examples/localize_night.py [OUT.png]

Builds the map from the sample training tour first when map.omap is not there (as
`omniloc map build sample-logs/train-cloudy.mcap -o map.omap` would)."""

import pathlib
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import omniloc  # noqa: E402

out = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else "night-tour.png")
if not pathlib.Path("map.omap").exists():
    omniloc.Map.build(["sample-logs/train-cloudy.mcap"]).save("map.omap")
m = omniloc.Map.load("map.omap")
single = m.localize("sample-logs/test-night.mcap")
tracked = m.track("sample-logs/test-night.mcap")
print(f"single image: {omniloc.report(single)['hit_ratio']:.1f} % in the right room, "
      f"tracked: {omniloc.report(tracked)['hit_ratio']:.1f} %")

_, map_poses = m.arrays()
fig, ax = plt.subplots(figsize=(10, 3.6))
ax.scatter(map_poses[:, 0], map_poses[:, 1], s=4, c="0.8", label="map images")
ax.plot(single["truth_x"], single["truth_y"], "k-", lw=1.5, label="ground truth")
hit = single["room"] == single["landed_room"]
ax.scatter(single["x"][hit], single["y"][hit], s=14, c="tab:green", label="single image, right room")
ax.scatter(single["x"][~hit], single["y"][~hit], s=14, c="tab:red", marker="x", label="single image, wrong room")
ax.plot(tracked["x"], tracked["y"], "-", c="tab:blue", lw=1, label="tracked (causal)")
ax.set_aspect("equal")
ax.set_xlabel("x (m)")
ax.set_ylabel("y (m)")
ax.set_title("omniloc: the night test tour against a map of a cloudy day")
ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1), fontsize=8)
fig.tight_layout()
fig.savefig(out, dpi=110)
print(f"wrote {out} ({np.count_nonzero(hit)} of {len(single)} single-image estimates in the right room)")
