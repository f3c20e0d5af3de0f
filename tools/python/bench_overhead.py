#!/usr/bin/env python3
"""The cost of a Python call against the same library call from Rust, for the nominal L1
synthesis of examples/paper-waypoint.toml (BENCHMARKS.md, "Python package").

    python tools/python/bench_overhead.py [--runs 15]

Each round times one library call from Rust inside the extension
(`sightline_front::synth::run_nominal`, no Python in the loop) and one
`sightline.synthesize(A, B, C, H, objective="l1", horizon=200)` from Python (numpy arrays in,
checks, the same library call, the response's arrays and the report out), alternating so that
both see the same load; it prints the medians and the overhead.
"""

import argparse
import os
import statistics
import time

import numpy as np

import sightline
from sightline import _sightline

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=15)
    args = ap.parse_args()
    cfg = os.path.join(ROOT, "examples", "paper-waypoint.toml")
    a1 = np.array([[1.0, 0.1], [0.0, 1.0]])
    A = np.kron(np.eye(2), a1)
    B = np.kron(np.eye(2), np.array([[0.0], [1.0]]))
    C = np.kron(np.eye(2), np.array([[1.0, 0.0]]))
    H = np.ascontiguousarray(-C.T)
    rust, py = [], []
    _sightline.bench_synth_rust(cfg, 1)  # warm up
    sightline.synthesize(A, B, C, H)
    for _ in range(args.runs):
        rust.extend(_sightline.bench_synth_rust(cfg, 1))
        t = time.perf_counter()
        k = sightline.synthesize(A, B, C, H, objective="l1", horizon=200)
        py.append(time.perf_counter() - t)
        assert k.status == "optimal"
    mr, mp = statistics.median(rust), statistics.median(py)
    print(f"runs {args.runs}; load average {os.getloadavg()[0]:.2f}")
    print(f"Rust library call: median {mr * 1e3:.1f} ms (min {min(rust) * 1e3:.1f})")
    print(f"Python synthesize: median {mp * 1e3:.1f} ms (min {min(py) * 1e3:.1f})")
    print(f"overhead: {100 * (mp / mr - 1):+.2f} % of the median, {100 * (min(py) / min(rust) - 1):+.2f} % of the minimum")


if __name__ == "__main__":
    main()
