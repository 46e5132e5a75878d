"""The Python API's cost beside the command line's, in one run:

    python -m omniloc.bench [--log sample-logs/test-night.mcap] [--train ...] [--repeats 5]

`Map.localize` on a log against `omniloc localize` (the per-image wall time it prints, map loading
excluded on both sides), and `omniloc.describe` on numpy images against `omniloc describe` on the
log (the per-image time it prints). Best of `repeats` on each side, alternating, so both see the
same machine."""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import tempfile
import time

import omniloc
from omniloc.fleet import find_binary


def _cli_ms(command, pattern: str) -> float:
    out = subprocess.run(command, check=True, capture_output=True, text=True).stdout
    m = re.search(pattern, out)
    if not m:
        raise RuntimeError(f"{' '.join(command)}: no timing in {out!r}")
    return float(m.group(1))


def main() -> int:
    p = argparse.ArgumentParser(prog="python -m omniloc.bench", description=__doc__.split("\n\n")[0])
    p.add_argument("--log", default="sample-logs/test-night.mcap")
    p.add_argument("--train", default="sample-logs/train-cloudy.mcap")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--binary")
    a = p.parse_args()
    exe = find_binary(a.binary)
    work = tempfile.mkdtemp(prefix="omniloc-bench-")
    map_path = os.path.join(work, "map.omap")
    subprocess.run([exe, "map", "build", a.train, "-o", map_path], check=True, capture_output=True)
    m = omniloc.Map.load(map_path)
    log = omniloc.read_log(a.log)
    n = len(log)
    cli_loc, py_loc, cli_desc, py_desc = [], [], [], []
    for _ in range(a.repeats):
        cli_loc.append(_cli_ms([exe, "localize", map_path, a.log, "-o", os.path.join(work, "e.mcap")],
                               r"\(([\d.]+) ms/image wall"))
        t = time.perf_counter()
        m.localize(a.log)
        py_loc.append((time.perf_counter() - t) * 1000 / n)
        cli_desc.append(_cli_ms([exe, "describe", a.log, "-o", os.path.join(work, "d.mcap")],
                                r"\(([\d.]+) ms/image"))
        t = time.perf_counter()
        omniloc.describe(log.images, log.calibration)
        py_desc.append((time.perf_counter() - t) * 1000 / n)
    print(f"{n} images of {a.log}, best of {a.repeats}, ms per image (wall, all cores)")
    print(f"{'':<34} {'command':>8} {'python':>8} {'python/command':>15}")
    for name, c, py in (("localize (a log)", cli_loc, py_loc), ("describe (log vs numpy images)", cli_desc, py_desc)):
        print(f"{name:<34} {min(c):>8.2f} {min(py):>8.2f} {min(py) / min(c):>14.2f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
