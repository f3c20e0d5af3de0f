#!/usr/bin/env python3
"""The cost of a Python call against the same library call from Rust, for the nominal L1
synthesis of examples/paper-waypoint.toml (BENCHMARKS.md, "Python package").

    python tools/python/bench_overhead.py [--rounds 41]

Both sides run the same compiled library (the installed extension, a release build with
`pip install .`) on the same plant, cost and horizon:

* Rust: `_sightline.bench_synth_rust`, timed inside Rust with no Python in the loop: validate
  the configuration, `sightline_front::synth::run_nominal`, realise the controller and build its
  file (what `synthesize` does once its arguments are read; the TOML is read once, untimed);
* Python: `sightline.synthesize(A, B, C, H, objective="l1", horizon=200, eps_w=1, eps_e=1)`
  timed with `time.perf_counter` around the call: numpy arrays checked and converted, the same
  library calls, the `Controller` object returned.

The two are interleaved round by round, in alternating order (Rust first in even rounds,
Python first in odd ones), so that a loaded machine slows both alike; each side is warmed up
first. It prints the medians, the median of the per-round ratios, and the load average before
and after. Both sides must reach the same objective (checked).
"""

import argparse
import os
import platform
import statistics
import time

import numpy as np

import sightline
from sightline import _sightline

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def plant():
    """The matrices of examples/paper-waypoint.toml."""
    a1 = np.array([[1.0, 0.1], [0.0, 1.0]])
    A = np.kron(np.eye(2), a1)
    B = np.kron(np.eye(2), np.array([[0.0], [1.0]]))
    C = np.kron(np.eye(2), np.array([[1.0, 0.0]]))
    H = np.ascontiguousarray(-C.T)
    return A, B, C, H


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=41)
    ap.add_argument("--warmup", type=int, default=3)
    args = ap.parse_args()
    cfg = os.path.join(ROOT, "examples", "paper-waypoint.toml")
    A, B, C, H = plant()

    def rust():
        (t,), objective = _sightline.bench_synth_rust(cfg, 1)
        return t, objective

    def python():
        t = time.perf_counter()
        k = sightline.synthesize(A, B, C, H, objective="l1", horizon=200, eps_w=1.0, eps_e=1.0)
        dt = time.perf_counter() - t
        assert k.status == "optimal", k.status
        return dt, k.objective

    for _ in range(args.warmup):
        rust()
        python()
    load0 = os.getloadavg()
    rs, ps, ratios = [], [], []
    for i in range(args.rounds):
        if i % 2 == 0:
            (r, ro), (p, po) = rust(), python()
        else:
            (p, po), (r, ro) = python(), rust()
        assert abs(ro - po) <= 1e-12 * max(1.0, abs(ro)), (ro, po)
        rs.append(r)
        ps.append(p)
        ratios.append(p / r)
    load1 = os.getloadavg()
    mr, mp = statistics.median(rs), statistics.median(ps)
    print(f"machine: {platform.machine()}, {os.cpu_count()} logical CPUs, Python {platform.python_version()}")
    print(f"rounds {args.rounds} (after {args.warmup} warm-up rounds), interleaved; objective {ro:.9f}")
    print(f"load average (1 min) before {load0[0]:.2f}, after {load1[0]:.2f}")
    print(f"Rust library call: median {mr * 1e3:.2f} ms (min {min(rs) * 1e3:.2f}, max {max(rs) * 1e3:.2f})")
    print(f"Python synthesize: median {mp * 1e3:.2f} ms (min {min(ps) * 1e3:.2f}, max {max(ps) * 1e3:.2f})")
    print(
        f"overhead: {100 * (mp / mr - 1):+.2f} % of the medians, "
        f"{100 * (statistics.median(ratios) - 1):+.2f} % median per-round ratio, "
        f"{100 * (min(ps) / min(rs) - 1):+.2f} % of the minima"
    )


if __name__ == "__main__":
    main()
