#!/usr/bin/env python3
"""Reference values for the robust waypoint program beyond the paper's parameters:
``tracking_states`` (the tracked rows ``[I 0] Phi_xe`` and ``[I 0] Phi_xw H``) and a slope
``S > 1`` (where the gamma row's closeness coefficient is ``c = max(1, S)``).

The program at fixed gamma, written from the README / Section 4.3 (independently of the Rust code):

    minimise    ||Z(gamma)||  (L1, or squared H2)      Z = diag(Q^1/2, R^1/2) Phi diag(delta_ref H, gamma I)
    subject to  Phi achievable (FIR, horizon T; the Model of sls_reference.py),
                (S + R0/r) a_e + (delta_ref/r) a_w + r_ref/r <= 1 - margin,
                c (delta_ref a_w + r_ref) + R0 <= gamma (1 - S a_e),
                ||[I 0] Phi_xe||_L1 <= a_e,  ||[I 0] Phi_xw H||_L1 <= a_w

with ``margin = 1e-6`` (sightline's ``SearchSettings::condition_margin`` default: the robustness
row is imposed with that margin).

Run:  python3 tools/reference/robust_extensions.py --out crates/robust/tests/fixtures/
"""

import argparse
import os
import sys

import numpy as np
import cvxpy as cp

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from sls_reference import (SYSTEMS, Model, header, write, solve, finite_or_none, l1_taps,  # noqa: E402
                           recomputed_norms, achievability_residual)

MARGIN = 1e-6


def tracked_fixed(s, T, ft, objective, gamma, P, tracking):
    mdl = Model(s, T, ft, "full")
    n = s["A"].shape[0]
    sel = np.eye(n)[tracking] if tracking is not None else np.eye(n)
    ae = cp.Variable(nonneg=True)
    aw = cp.Variable(nonneg=True)
    c = max(1.0, P["S"])
    cons = list(mdl.constraints)
    cons += [cp.max(cp.sum(cp.abs(sel @ mdl.Xe), axis=1)) <= ae,
             cp.max(cp.sum(cp.abs(sel @ (mdl.Xw @ mdl.kH)), axis=1)) <= aw]
    cons += [(P["S"] + P["R0"] / P["r"]) * ae + (P["delta_ref"] / P["r"]) * aw
             + P["r_ref"] / P["r"] <= 1 - MARGIN]
    cons += [c * (P["delta_ref"] * aw + P["r_ref"]) + P["R0"] <= gamma * (1 - P["S"] * ae)]
    obj = mdl.l1_z(P["delta_ref"], gamma) if objective == "l1" else mdl.h2sq_z(P["delta_ref"], gamma)
    prob = cp.Problem(cp.Minimize(obj), cons)
    info = solve(prob)
    entry = dict(system=s["name"], horizon=T, feedthrough=ft, objective=objective,
                 parameters=dict(P, gamma=gamma, condition_margin=MARGIN),
                 tracking_states=tracking, optimal_value=finite_or_none(prob.value), **info)
    if info["status"] in ("optimal", "optimal_inaccurate"):
        taps = mdl.taps()
        nr = recomputed_norms(s, taps, P["delta_ref"], gamma)
        entry["z_l1"], entry["z_h2_squared"] = nr["z_l1"], nr["z_h2_squared"]
        entry["tracked_phi_xe_l1"] = l1_taps(sel @ taps["xe"])
        entry["tracked_phi_xw_h_l1"] = l1_taps(sel @ taps["xw"] @ s["H"])
        entry["achievability_residual"] = achievability_residual(s, taps)
    return entry


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    s = SYSTEMS["paper-waypoint"]
    # S > 1 needs ||[I 0] Phi_xe||_L1 < 1/S, but on the paper's plant the smallest achievable
    # value is 1.13 (T = 50, strictly proper; 1.08 with feedthrough). Measuring the positions in
    # quarter units (C -> 4 C, the same plant otherwise) divides Phi_xe by 4.
    s4 = dict(s, name="paper-waypoint-c4",
              description="paper-waypoint with the perception output in quarter units (C = 4 C)",
              C=4.0 * s["C"])
    SYSTEMS[s4["name"]] = s4
    paper = dict(S=0.25, R0=0.05, r=1.0, delta_ref=0.01, r_ref=0.05)
    steep = dict(S=2.0, R0=0.01, r=1.0, delta_ref=0.005, r_ref=0.02)
    cases = []
    for (sy, P, tracking, gammas) in [(s, paper, [0, 2], [0.2, 0.4]),
                                      (s4, steep, [0, 2], [0.4, 0.8]),
                                      (s4, steep, None, [0.8])]:
        for ft in (False, True):
            for obj in ("l1", "h2_squared"):
                for g in gammas:
                    e = tracked_fixed(sy, 50, ft, obj, g, P, tracking)
                    print(f"S={P['S']} tracking={tracking} ft={ft} {obj} gamma={g}: "
                          f"{e['status']} {e['optimal_value']}", flush=True)
                    cases.append(e)
    out = header("robust_extensions", ["paper-waypoint", "paper-waypoint-c4"])
    out["generator"] = "tools/reference/robust_extensions.py"
    out["fixed_gamma"] = cases
    write(os.path.join(args.out, "robust_extensions.json"), out)


if __name__ == "__main__":
    main()
