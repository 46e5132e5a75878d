#!/usr/bin/env python3
"""The method's descriptors as a Python place-recognition stack computes them, beside omniloc's.

The peer: Pillow decodes each JPEG to grey (libjpeg-turbo, in grey mode: no colour conversion),
numpy unwarps it through a precomputed bilinear table, and numpy computes HOG or gist with the
parameters omniloc's defaults use (local contrast normalisation, 32 bands x 8 bins; 8
orientations x 2 scales x 16 blocks, the Gabor bank by FFT). It checks that its descriptors are
omniloc's (cosine per image), then times both on the same images, one thread each:

  - the peer, per image: decode + unwarp + describe, in this process;
  - omniloc, per image: the whole `omniloc describe LOG --descriptor D` command with
    RAYON_NUM_THREADS=1, over the log that `omniloc ingest` makes of the same folder.

Usage (a COLD-layout folder, e.g. `omniloc simulate --frames 300 -o DIR`):

  OMP_NUM_THREADS=1 python3 scripts/numpy_peer.py DIR --omniloc target/release/omniloc

Needs numpy and Pillow; with scipy, its FFTs are scipy's in single precision (faster than
numpy's, which computes in double). Prints one line per descriptor and a summary.
"""

import argparse
import json
import os
import pathlib
import struct
import subprocess
import sys
import tempfile
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from PIL import Image  # noqa: E402

try:  # scipy's FFT keeps single precision (numpy's computes in double): the faster peer
    import scipy.fft as fft  # noqa: E402
except ImportError:
    fft = np.fft

ROWS, COLUMNS = 128, 512


def unwarp_table(calib):
    """Per panorama cell: the four source pixels' flat indices and bilinear weights."""
    r = np.arange(ROWS)[:, None] + 0.5
    c = np.arange(COLUMNS)[None, :]
    radius = calib["outer_radius"] - (calib["outer_radius"] - calib["inner_radius"]) * r / ROWS
    angle = calib["first_column_angle"] - 2 * np.pi * c / COLUMNS
    x = calib["center_x"] + radius * np.cos(angle) - 0.5
    y = calib["center_y"] + radius * np.sin(angle) - 0.5
    x0, y0 = np.floor(x), np.floor(y)
    ax, ay = x - x0, y - y0
    w, h = calib["width"], calib["height"]
    cx = lambda v: np.clip(v, 0, w - 1).astype(np.int64)  # noqa: E731
    cy = lambda v: np.clip(v, 0, h - 1).astype(np.int64)  # noqa: E731
    idx = [cy(y0) * w + cx(x0), cy(y0) * w + cx(x0 + 1), cy(y0 + 1) * w + cx(x0), cy(y0 + 1) * w + cx(x0 + 1)]
    weights = [(1 - ax) * (1 - ay), ax * (1 - ay), (1 - ax) * ay, ax * ay]
    return [i.ravel() for i in idx], [wt.ravel().astype(np.float32) for wt in weights]


def panorama(path, table):
    image = Image.open(path)
    image.draft("L", image.size)  # decode the luma plane alone, at full size
    flat = np.asarray(image.convert("L"), dtype=np.float32).ravel() / 255.0
    idx, weights = table
    return sum(wt * flat[i] for i, wt in zip(idx, weights)).reshape(ROWS, COLUMNS)


def box_mean(v, radius):
    """Box mean over (2r+1)^2: columns wrap, rows clamp (the window shrinks at the edges)."""
    rows, cols = v.shape
    padded = np.concatenate([v[:, cols - radius:], v, v[:, : radius + 1]], axis=1)
    cum = np.concatenate([np.zeros((rows, 1), v.dtype), np.cumsum(padded, axis=1)], axis=1)
    horizontal = (cum[:, 2 * radius + 1: 2 * radius + 1 + cols] - cum[:, :cols]) / (2 * radius + 1)
    cum = np.concatenate([np.zeros((1, cols), v.dtype), np.cumsum(horizontal, axis=0)], axis=0)
    lo = np.maximum(np.arange(rows) - radius, 0)
    hi = np.minimum(np.arange(rows) + radius + 1, rows)
    return (cum[hi] - cum[lo]) / (hi - lo)[:, None]


def local_contrast(v, radius=6):
    mean = box_mean(v, radius)
    var = np.maximum(box_mean(v * v, radius) - mean * mean, 0.0)
    return (v - mean) / (np.sqrt(var) + 0.02)


def hog(p, cells=32, bins=8):
    p = box_mean(local_contrast(p), 2)
    gx = np.roll(p, -1, axis=1) - np.roll(p, 1, axis=1)
    down = np.concatenate([p[1:], p[-1:]])
    up = np.concatenate([p[:1], p[:-1]])
    gy = down - up
    mag = np.hypot(gx, gy)
    pos = np.mod(np.arctan2(gy, gx), np.pi) / (np.pi / bins) - 0.5
    lo = np.floor(pos)
    frac = pos - lo
    lo = lo.astype(np.int64) % bins
    hi = (lo + 1) % bins
    cell = (np.arange(ROWS) * cells // ROWS)[:, None] * bins
    hist = np.bincount((cell + lo).ravel(), (mag * (1 - frac)).ravel(), cells * bins)
    hist += np.bincount((cell + hi).ravel(), (mag * frac).ravel(), cells * bins)
    return hist / max(np.linalg.norm(hist), 1e-12)


def gabor_bank(rows, columns, orientations=8, f0=0.18):
    fy = np.fft.fftfreq(rows)[:, None]
    fx = np.fft.fftfreq(columns)[None, :]
    sr = 0.55 * f0
    sa = 0.6 * f0 * min(np.tan(np.pi / (2 * orientations)), 1.0)
    bank = []
    for k in range(orientations):
        theta = np.pi * k / orientations
        u = fx * np.cos(theta) + fy * np.sin(theta)
        v = -fx * np.sin(theta) + fy * np.cos(theta)
        bank.append(np.exp(-((u - f0) ** 2) / (2 * sr * sr) - v * v / (2 * sa * sa)).astype(np.float32))
    return bank


BANKS = {}


def gist(p, scales=2, blocks=16):
    image = local_contrast(p)
    out = []
    for s in range(scales):
        if s > 0:
            image = 0.25 * (image[0::2, 0::2] + image[0::2, 1::2] + image[1::2, 0::2] + image[1::2, 1::2])
        rows, cols = image.shape
        bank = BANKS.setdefault((rows, cols), gabor_bank(2 * rows, cols))
        padded = (np.concatenate([image, image[::-1]]) - image.mean()).astype(np.float32)
        spectrum = fft.fft2(padded.astype(np.complex64))
        ceil = lambda a: -(-a // blocks)  # noqa: E731
        counts = np.array([ceil((b + 1) * rows) - ceil(b * rows) for b in range(blocks)])
        block_of = np.arange(rows) * blocks // rows
        for g in bank:
            magnitude = np.abs(fft.ifft2(spectrum * g)[:rows]).sum(axis=1)
            out.extend(np.bincount(block_of, magnitude, blocks) / (np.maximum(counts, 1) * cols))
    out = np.asarray(out)
    return out / max(np.linalg.norm(out), 1e-12)


def read_npy(path):
    data = pathlib.Path(path).read_bytes()
    header_len = struct.unpack("<H", data[8:10])[0]
    shape = eval(data[10:10 + header_len].decode())["shape"]  # noqa: S307 (our own file)
    return np.frombuffer(data[10 + header_len:], dtype="<f4").reshape(shape)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("folder", type=pathlib.Path, help="a COLD-layout folder (omni_cam/*.jpeg, omni_calib.json)")
    parser.add_argument("--omniloc", default="target/release/omniloc", help="the omniloc binary")
    parser.add_argument("--images", type=int, default=300, help="images timed (the first N)")
    parser.add_argument("--descriptor", choices=["hog", "gist", "both"], default="both")
    args = parser.parse_args()
    cam = args.folder / "omni_cam"
    calib = json.loads((cam / "omni_calib.json").read_text())
    files = sorted(cam.glob("*.jpeg"))[: args.images]
    table = unwarp_table(calib)
    with tempfile.TemporaryDirectory() as tmp:
        # omniloc ingests the whole folder: the peer times the first N images, omniloc all of the
        # log's, each per image.
        log = pathlib.Path(tmp) / "log.mcap"
        subprocess.run([args.omniloc, "ingest", str(args.folder), "-o", str(log)], check=True, capture_output=True)
        frames = len(list(cam.glob("*.jpeg")))
        env = dict(os.environ, RAYON_NUM_THREADS="1")
        ratios = []
        for name, describe in [("hog", hog), ("gist", gist)]:
            if args.descriptor not in (name, "both"):
                continue
            start = time.perf_counter()
            peer = np.stack([describe(panorama(f, table)) for f in files])
            peer_ms = (time.perf_counter() - start) * 1000 / len(files)
            prefix = pathlib.Path(tmp) / name
            start = time.perf_counter()
            subprocess.run([args.omniloc, "describe", str(log), "--descriptor", name, "--npy", str(prefix)],
                           check=True, capture_output=True, env=env)
            ours_ms = (time.perf_counter() - start) * 1000 / frames
            ours = read_npy(str(prefix) + ".npy")
            # omniloc's log is in time order, as the file names sort.
            cosine = np.sum(ours[: len(files)] * peer, axis=1)
            ratios.append(peer_ms / ours_ms)
            print(f"{name}: numpy peer {peer_ms:.1f} ms/image, omniloc {ours_ms:.2f} ms/image "
                  f"(one thread each, {len(files)} and {frames} images): {peer_ms / ours_ms:.1f}x; "
                  f"the same descriptors: cosine min {cosine.min():.5f}, mean {cosine.mean():.5f}")
    print(f"summary: omniloc is {min(ratios):.1f}x to {max(ratios):.1f}x the numpy peer per image, one thread each")


if __name__ == "__main__":
    sys.exit(main())
