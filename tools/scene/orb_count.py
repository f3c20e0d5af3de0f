#!/usr/bin/env python3
"""Counts ORB features (OpenCV's standard detector) in PNG frames.

    python3 -m venv /tmp/cv && /tmp/cv/bin/pip install opencv-python-headless numpy
    /tmp/cv/bin/python tools/scene/orb_count.py FRAME.png [FRAME.png ...]

Uses cv2.ORB_create with OpenCV's defaults (8 levels, scale 1.2, FAST threshold 20, edge
threshold 31) except nfeatures, raised to 100000 so the count is what the detector finds rather
than the default cap of 500.
"""
import sys

import cv2

orb = cv2.ORB_create(nfeatures=100000)
counts = []
for path in sys.argv[1:]:
    img = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
    if img is None:
        sys.exit(f"cannot read {path}")
    n = len(orb.detect(img, None))
    counts.append(n)
    print(f"{path}: {img.shape[1]}x{img.shape[0]}, {n} ORB features")
if len(counts) > 1:
    s = sorted(counts)
    print(f"{len(s)} frames: min {s[0]}, median {s[len(s) // 2]}, max {s[-1]}")
