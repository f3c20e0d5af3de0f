#!/usr/bin/env python3
"""Load a Sightline controller.npz into python-control, close the loop with the plant, and check
that the closed-loop response from the perception error e to the state x equals Phi_xe.

    sightline synth --preset paper-waypoint --save controller.json   # also writes controller.npz
    python3 examples/python/load_controller.py controller.npz
    python3 examples/python/load_controller.py small.npz --reference controller.npz

The npz holds the realisation  xi+ = A xi + B y,  u = C xi + D y  (A, B, C, D, dt), the plant
x+ = plant_A x + plant_B u + plant_H w,  y = plant_C x + e,  and, for a controller with FIR taps
(fir_taps = True), phi_xw, phi_xe, phi_uw, phi_ue with index t = delay (docs/CONVENTIONS.md).
A reduced controller (sightline reduce) has no taps; --reference compares its closed loop with
the full controller's.

A two-degree-of-freedom controller (feedforward = True) also holds its plan: ff_u (L x m),
ff_q (L x p), the start state ff_x0 and ff_period (L for a periodic plan, 0 when the last entry is
held). It applies u(k) = ff_u[i] + C xi + D (y - ff_q[i]), xi+ = A xi + B (y - ff_q[i]) with
i = k mod L (or min(k, L - 1)); plan_step below is that step, and the script checks that the loop
started at ff_x0 follows ff_q.
Needs numpy, scipy, control (python3 -m venv /tmp/pc && /tmp/pc/bin/pip install numpy scipy control).
"""
import argparse

import control
import numpy as np


def load(path):
    f = np.load(path)
    k = control.ss(f["A"], f["B"], f["C"], f["D"], float(f["dt"]))
    return f, k


def closed_loop(f, k):
    """The loop u = K (C x + e), x+ = A x + B u as one python-control system with state
    [x; xi], input e and outputs [x; u] (the plant is strictly proper, so the loop is well posed)."""
    a, b, c = f["plant_A"], f["plant_B"], f["plant_C"]
    ak, bk, ck, dk = (np.asarray(m) for m in control.ssdata(k))
    n = a.shape[0]
    acl = np.block([[a + b @ dk @ c, b @ ck], [bk @ c, ak]])
    bcl = np.vstack([b @ dk, bk])
    ccl = np.block([[np.eye(n), np.zeros((n, ak.shape[0]))], [dk @ c, ck]])
    dcl = np.vstack([np.zeros((n, dk.shape[1])), dk])
    loop = control.ss(acl, bcl, ccl, dcl, k.dt)
    return loop, n


def impulse_taps(sys, steps):
    """taps[t] = coefficient of z^-t of a discrete system (t = 0..steps-1)."""
    a, b, c, d = (np.asarray(m) for m in control.ssdata(sys))
    taps = [d]
    x = b
    for _ in range(1, steps):
        taps.append(c @ x)
        x = a @ x
    return np.array(taps)


def plan_index(f, k):
    """The plan entry used at step k (k counts steps since the start)."""
    period = int(f["ff_period"])
    return k % period if period > 0 else min(k, f["ff_u"].shape[0] - 1)


def plan_step(f, xi, y, k):
    """One step of a two-degree-of-freedom controller: (u, next xi)."""
    i = plan_index(f, k)
    dy = y - f["ff_q"][i]
    return f["ff_u"][i] + f["C"] @ xi + f["D"] @ dy, f["A"] @ xi + f["B"] @ dy


def follows_plan(f, steps):
    """Close the loop from the plan's start state without noise: the largest |y - q|."""
    x, xi, worst = f["ff_x0"].copy(), np.zeros(f["A"].shape[0]), 0.0
    for k in range(steps):
        y = f["plant_C"] @ x
        worst = max(worst, float(np.abs(y - f["ff_q"][plan_index(f, k)]).max()))
        u, xi = plan_step(f, xi, y, k)
        x = f["plant_A"] @ x + f["plant_B"] @ u
    return worst


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("npz")
    ap.add_argument("--reference", help="a full controller.npz to compare a reduced one with")
    args = ap.parse_args()
    f, k = load(args.npz)
    print(f"controller: order {k.nstates}, {k.ninputs} measurements -> {k.noutputs} inputs, dt = {k.dt}")
    loop, n = closed_loop(f, k)
    print(f"closed loop (state [x; xi], input e, outputs [x; u]): order {loop.nstates}")
    ok = True
    if bool(f["fir_taps"]):
        phi_xe, phi_ue = f["phi_xe"], f["phi_ue"]
        horizon = phi_xe.shape[0] - 1
        steps = horizon + 21
        h = impulse_taps(loop, steps)
        hx, hu = h[:, :n, :], h[:, n:, :]
        dx = np.abs(hx[: horizon + 1] - phi_xe).max()
        du = np.abs(hu[: horizon + 1] - phi_ue).max()
        tail = max(np.abs(hx[horizon + 1 :]).max(), np.abs(hu[horizon + 1 :]).max())
        scale = max(1.0, np.abs(phi_xe).max(), np.abs(phi_ue).max())
        print(f"FIR horizon T = {horizon}")
        print(f"max |impulse(e -> x)[t] - Phi_xe(t)|, t = 0..T: {dx:.3e}")
        print(f"max |impulse(e -> u)[t] - Phi_ue(t)|, t = 0..T: {du:.3e}")
        print(f"max |impulse| at t = T+1..T+20 (zero for an FIR loop): {tail:.3e}")
        ok = ok and max(dx, du, tail) <= 1e-8 * scale
    else:
        print("no FIR taps in this file (a reduced controller)")
    if "feedforward" in f.files and bool(f["feedforward"]):
        steps = 3 * f["ff_u"].shape[0]
        dev = follows_plan(f, steps)
        scale = max(1.0, float(np.abs(f["ff_q"]).max()))
        print(f"feedforward plan: {f['ff_u'].shape[0]} steps, period {int(f['ff_period'])}; "
              f"max |y - q| over {steps} steps from ff_x0: {dev:.3e}")
        ok = ok and dev <= 1e-8 * scale
    if args.reference:
        g, kf = load(args.reference)
        full, _ = closed_loop(g, kf)
        steps = 400
        a = impulse_taps(loop, steps)[:, :n, :]
        b = impulse_taps(full, steps)[:, :n, :]
        # L1 (induced l_inf) norm of the difference over the first `steps` taps.
        diff = np.abs(a - b).sum(axis=(0, 2)).max()
        print(f"||Phi_xe(reduced) - Phi_xe(full)||_L1 over {steps} taps: {diff:.3e}")
    print("OK: the closed loop in python-control reproduces the stored response" if ok else "MISMATCH")
    raise SystemExit(0 if ok else 1)


if __name__ == "__main__":
    main()
