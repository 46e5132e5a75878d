#!/usr/bin/env python3
"""Draws the ring `omniloc calibrate` found on the image it found it in: the outer (the mirror's
rim) and inner circle (the camera's reflection) and the centre, in green; optionally another
centre (a published calibration's) as a red cross, to compare. Needs Pillow.

usage: ring_picture.py IMAGE CALIBRATION.json OUT.png [--compare-centre X,Y] [--width 960]
"""
import argparse
import json

from PIL import Image, ImageDraw


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("image")
    ap.add_argument("calibration")
    ap.add_argument("out")
    ap.add_argument("--compare-centre")
    ap.add_argument("--width", type=int, default=960)
    a = ap.parse_args()
    c = json.load(open(a.calibration))
    img = Image.open(a.image).convert("RGB")
    k = a.width / img.width
    img = img.resize((a.width, round(img.height * k)), Image.LANCZOS)
    d = ImageDraw.Draw(img)
    cx, cy = c["center_x"] * k, c["center_y"] * k
    for r in (c["inner_radius"], c["outer_radius"]):
        d.ellipse([cx - r * k, cy - r * k, cx + r * k, cy + r * k], outline=(40, 230, 60), width=2)
    d.ellipse([cx - 3, cy - 3, cx + 3, cy + 3], fill=(40, 230, 60))
    if a.compare_centre:
        x, y = (float(v) * k for v in a.compare_centre.split(","))
        d.line([x - 6, y, x + 6, y], fill=(230, 40, 40), width=2)
        d.line([x, y - 6, x, y + 6], fill=(230, 40, 40), width=2)
    img.save(a.out)


if __name__ == "__main__":
    main()
