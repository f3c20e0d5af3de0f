#!/usr/bin/env python3
"""Independent reference for sightline-vo: OpenCV's ORB + BFMatcher + solvePnPRansac on the same
rendered frames and depth maps that the Rust test renders.

Input: a folder written by `cargo run --release -p sightline-vo --example vo_export -- DIR`
(`meta.json`, grayscale `*.pgm`, depth `*.f32` = little-endian float32, row-major, metres along
the optical axis). Output: a JSON fixture with, for each query, OpenCV's world-to-camera pose
(OpenCV camera frame: x right, y down, z forward), its match and inlier counts.

Nothing here comes from the Rust code: features, matching and pose are OpenCV's.

    python3 -m venv /tmp/cv && /tmp/cv/bin/pip install opencv-python-headless numpy
    /tmp/cv/bin/python tools/reference/vo_reference.py DIR --out crates/vo/tests/fixtures/opencv_vo.json
"""
import argparse
import json
import platform
import sys

import cv2
import numpy as np


def load(d, name, w, h):
    img = cv2.imread(f"{d}/{name}.pgm", cv2.IMREAD_GRAYSCALE)
    assert img is not None and img.shape == (h, w), name
    depth = np.fromfile(f"{d}/{name}.f32", dtype="<f4")
    assert depth.size == w * h, name
    return img, depth.reshape(h, w)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dir")
    ap.add_argument("--out", required=True)
    ap.add_argument("--features", type=int, default=3500)
    ap.add_argument("--ratio", type=float, default=0.8)
    ap.add_argument("--threshold", type=float, default=2.5)
    args = ap.parse_args()
    meta = json.load(open(f"{args.dir}/meta.json"))
    w, h = meta["width"], meta["height"]
    k = np.array([[meta["fx"], 0, meta["cx"]], [0, meta["fy"], meta["cy"]], [0, 0, 1]], dtype=np.float64)
    orb = cv2.ORB_create(nfeatures=args.features, scaleFactor=1.2, nlevels=8, fastThreshold=15)
    bf = cv2.BFMatcher(cv2.NORM_HAMMING)
    cv2.setRNGSeed(0)
    out = []
    for q in meta["queries"]:
        db = meta["database"][q["database_frame"]]
        dimg, ddepth = load(args.dir, db["name"], w, h)
        qimg, _ = load(args.dir, q["name"], w, h)
        kd, dd = orb.detectAndCompute(dimg, None)
        kq, dq = orb.detectAndCompute(qimg, None)
        rw = np.array(db["rotation"], dtype=np.float64)  # world -> camera, row-major 3x3
        tw = np.array(db["translation"], dtype=np.float64)
        # 3D points of the database keypoints from the depth (nearest pixel), world frame.
        pts, keep = [], []
        for i, kp in enumerate(kd):
            u, v = kp.pt
            x, y = int(round(u)), int(round(v))
            if not (0 <= x < w and 0 <= y < h):
                continue
            z = float(ddepth[y, x])
            if not np.isfinite(z) or z <= 0 or z > 150:
                continue
            pc = np.array([(u - k[0, 2]) / k[0, 0] * z, (v - k[1, 2]) / k[1, 1] * z, z])
            pts.append(rw.T @ (pc - tw))
            keep.append(i)
        pts = np.array(pts)
        dd_kept = dd[keep]
        knn = bf.knnMatch(dq, dd_kept, k=2)
        good = [m[0] for m in knn if len(m) == 2 and m[0].distance < args.ratio * m[1].distance and m[0].distance <= 64]
        obj = np.array([pts[m.trainIdx] for m in good], dtype=np.float64)
        img = np.array([kq[m.queryIdx].pt for m in good], dtype=np.float64)
        rec = {"name": q["name"], "matches": len(good)}
        if len(good) >= 15:
            ok, rvec, tvec, inl = cv2.solvePnPRansac(obj, img, k, None, iterationsCount=1000,
                                                     reprojectionError=args.threshold, confidence=0.999,
                                                     flags=cv2.SOLVEPNP_AP3P)
            if ok and inl is not None and len(inl) >= 4:
                inl = inl.ravel()
                rvec, tvec = cv2.solvePnPRefineLM(obj[inl], img[inl], k, None, rvec, tvec)
                r, _ = cv2.Rodrigues(rvec)
                rec.update(ok=True, inliers=int(len(inl)), rotation=r.tolist(), translation=tvec.ravel().tolist())
                centre = -r.T @ tvec.ravel()
                truth = np.array(q["camera_centre"])
                rec["centre_error_m"] = float(np.abs(centre - truth).max())
            else:
                rec.update(ok=False)
        else:
            rec.update(ok=False)
        out.append(rec)
        print(rec["name"], rec["matches"], rec.get("inliers"), rec.get("centre_error_m"), file=sys.stderr)
    doc = {
        "what": "OpenCV ORB + BFMatcher (ratio test) + solvePnPRansac (AP3P) + solvePnPRefineLM on frames from vo_export",
        "settings": {"features": args.features, "scale_factor": 1.2, "levels": 8, "fast_threshold": 15,
                     "ratio": args.ratio, "max_distance": 64, "threshold_px": args.threshold, "max_depth": 150},
        "export": {"width": w, "height": h, "scene_seed": meta["scene_seed"]},
        "versions": {"python": platform.python_version(), "opencv": cv2.__version__, "numpy": np.__version__},
        "queries": out,
    }
    with open(args.out, "w") as f:
        json.dump(doc, f, indent=1)


if __name__ == "__main__":
    main()
