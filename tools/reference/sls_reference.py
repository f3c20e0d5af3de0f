#!/usr/bin/env python3
"""Independent reference values for the FIR system level synthesis problems of sightline-sls.

Formulated directly from Appendix B of Dean, Matni, Recht, Ye, *Robust Guarantees for
Perception-Based Control*, with the index conventions of docs/CONVENTIONS.md:

  taps t = 1..T (plus the lag-0 tap Phi_ue(0) = D when ``feedthrough``), Phi(T+1) = 0,

  row achievability     Phi_xw(1) = I,    Phi_xw(t+1) = A Phi_xw(t) + B Phi_uw(t)
                        Phi_xe(1) = B D,  Phi_xe(t+1) = A Phi_xe(t) + B Phi_ue(t)
  column achievability  Phi_xw(1) = I,    Phi_xw(t+1) = Phi_xw(t) A + Phi_xe(t) C
                        Phi_uw(1) = D C,  Phi_uw(t+1) = Phi_uw(t) A + Phi_ue(t) C

(the full redundant set, as the paper writes it, with the coefficient ``Phi_xe(t) C`` of
CONVENTIONS.md in place of the paper's printed ``Phi_xe(k+1) C``).

Weighted response ``Z = diag(Q^1/2, R^1/2) [Phi_xw Phi_xe; Phi_uw Phi_ue] diag(sw H, se I)``
with (sw, se) = (eps_w, eps_e) for the nominal problems and (delta_ref, gamma) for the robust ones.
``l1`` is the max over rows of the sum over taps and columns of |entries|; ``h2_squared`` is
``sum_t ||Z(t)||_F^2``.  Both include the lag-0 tap when ``feedthrough``.

Run:  python3 tools/reference/sls_reference.py --out crates/sls/tests/fixtures/

The script uses CVXPY with the Clarabel solver, scipy for the LQG Riccati/Lyapunov solutions,
and checks every optimal response by simulating the closed loop with the controller realised
from the response itself (K = Phi_ue - Phi_uw Phi_xw^-1 Phi_xe).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import sys
import time

import numpy as np
import scipy
import scipy.linalg as sla
import scipy.sparse as sp
import cvxpy as cp
import clarabel

SCHEMA_VERSION = 1

# Robust waypoint parameters (Section 4.3 of the paper), fixed by the task.
ROBUST = dict(S=0.25, R0=0.05, r=1.0, delta_ref=0.01, r_ref=0.05)


# ----------------------------------------------------------------------------------------------
# Systems
# ----------------------------------------------------------------------------------------------

def double_integrator(dt: float = 0.1):
    return np.array([[1.0, dt], [0.0, 1.0]]), np.array([[0.0], [1.0]])


def system_paper_waypoint():
    """2D double integrator in tracking-error form: state [p1, v1, p2, v2], H = -C^T."""
    a, b = double_integrator(0.1)
    A = sla.block_diag(a, a)
    B = sla.block_diag(b, b)
    C = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0]])
    return dict(name="paper-waypoint", A=A, B=B, C=C, H=-C.T, Q=np.eye(4), R=np.eye(2),
                eps_w=1.0, eps_e=1.0,
                description="2D double integrator dt=0.1, state [p1,v1,p2,v2], positions measured, "
                            "waypoint increments enter through H=-C^T (tracking-error form)")


def system_di_full():
    A, B = double_integrator(0.1)
    return dict(name="di-full", A=A, B=B, C=np.eye(2), H=np.eye(2), Q=np.eye(2), R=np.eye(1),
                eps_w=1.0, eps_e=1.0,
                description="1-axis double integrator dt=0.1, full (noisy) state measurement, "
                            "disturbance on every state")


def system_random_3():
    """Seeded random 3-state, 2-input, 2-output system; A scaled to spectral radius 1.1."""
    rng = np.random.default_rng(7)
    A = rng.standard_normal((3, 3))
    A = A * (1.1 / max(abs(np.linalg.eigvals(A))))
    B = rng.standard_normal((3, 2))
    C = rng.standard_normal((2, 3))
    return dict(name="random-3", A=A, B=B, C=C, H=np.eye(3), Q=np.eye(3), R=np.eye(2),
                eps_w=1.0, eps_e=1.0,
                description="numpy.random.default_rng(7): A, B, C standard normal drawn in that "
                            "order, A rescaled to spectral radius 1.1; H=I3, Q=I3, R=I2")


SYSTEMS = {s["name"]: s for s in (system_paper_waypoint(), system_di_full(), system_random_3())}


def sym_sqrt(M):
    w, V = np.linalg.eigh(M)
    return (V * np.sqrt(np.maximum(w, 0.0))) @ V.T


def sys_json(s):
    out = {"name": s["name"], "description": s["description"]}
    for k in ("A", "B", "C", "H", "Q", "R"):
        out[k] = s[k].tolist()
    out["eps_w"] = s["eps_w"]
    out["eps_e"] = s["eps_e"]
    return out


# ----------------------------------------------------------------------------------------------
# CVXPY model
# ----------------------------------------------------------------------------------------------

class Model:
    """FIR system response variables (taps 1..T laid side by side) and achievability constraints.

    Xw: n x nT (Phi_xw), Xe: n x pT (Phi_xe), Uw: m x nT (Phi_uw), Ue: m x pT (Phi_ue),
    D: m x p lag-0 tap of Phi_ue (a constant zero when strictly proper).
    """

    def __init__(self, s, T, feedthrough, constraints="full"):
        A, B, C = s["A"], s["B"], s["C"]
        n, m = B.shape
        p = C.shape[0]
        self.s, self.T, self.feedthrough = s, T, feedthrough
        self.n, self.m, self.p, self.nw = n, m, p, s["H"].shape[1]
        self.Xw = cp.Variable((n, n * T), name="Phi_xw")
        self.Xe = cp.Variable((n, p * T), name="Phi_xe")
        self.Uw = cp.Variable((m, n * T), name="Phi_uw")
        self.Ue = cp.Variable((m, p * T), name="Phi_ue")
        self.D = cp.Variable((m, p), name="D") if feedthrough else None
        Xw, Xe, Uw, Ue = self.Xw, self.Xe, self.Uw, self.Ue
        Dexpr = self.D if feedthrough else np.zeros((m, p))
        I = np.eye(n)
        kA = sp.kron(sp.eye(T - 1), sp.csr_matrix(A), format="csr")
        kC = sp.kron(sp.eye(T - 1), sp.csr_matrix(C), format="csr")
        cons = []
        # Row achievability: [zI - A, -B] Phi = [I, 0].
        cons += [Xw[:, :n] == I,
                 Xw[:, n:] == A @ Xw[:, :-n] + B @ Uw[:, :-n],
                 A @ Xw[:, -n:] + B @ Uw[:, -n:] == 0]
        cons += [Xe[:, :p] == B @ Dexpr,
                 Xe[:, p:] == A @ Xe[:, :-p] + B @ Ue[:, :-p],
                 A @ Xe[:, -p:] + B @ Ue[:, -p:] == 0]
        # Column achievability: Phi [zI - A; -C] = [I; 0].
        cons += [Uw[:, :n] == Dexpr @ C,
                 Uw[:, n:] == Uw[:, :-n] @ kA + Ue[:, :-p] @ kC,
                 Uw[:, -n:] @ A + Ue[:, -p:] @ C == 0]
        if constraints == "full":
            # The x-w column equations: implied by the three blocks above, kept as the paper does.
            cons += [Xw[:, :n] == I,
                     Xw[:, n:] == Xw[:, :-n] @ kA + Xe[:, :-p] @ kC,
                     Xw[:, -n:] @ A + Xe[:, -p:] @ C == 0]
        elif constraints == "paper-printed-index":
            # NEGATIVE CONTROL ONLY: the column equations with the paper's printed coefficient
            # Phi_xe(k+1) C (and Phi_ue(k+1) C) replacing the u-w column block. Not achievable.
            cons = cons[:6]
            cons += [Xw[:, n:] == Xw[:, :-n] @ kA + Xe[:, p:] @ kC, Xw[:, -n:] @ A == 0,
                     Uw[:, n:] == Uw[:, :-n] @ kA + Ue[:, p:] @ kC, Uw[:, -n:] @ A == 0]
        elif constraints != "minimal":
            raise ValueError(constraints)
        self.constraints = cons
        self.kH = sp.kron(sp.eye(T), sp.csr_matrix(s["H"]), format="csr")

    # Weighted response Z with column scalings sw (on H w) and se (on e). se may be a Parameter.
    def z_blocks(self, sw, se):
        s = self.s
        Qh, Rh = sym_sqrt(s["Q"]), sym_sqrt(s["R"])
        Zx = Qh @ cp.hstack([sw * (self.Xw @ self.kH), se * self.Xe])
        Zu = Rh @ cp.hstack([sw * (self.Uw @ self.kH), se * self.Ue])
        Zu0 = (Rh @ (se * self.D)) if self.feedthrough else None
        return Zx, Zu, Zu0

    def l1_z(self, sw, se):
        Zx, Zu, Zu0 = self.z_blocks(sw, se)
        rx = cp.sum(cp.abs(Zx), axis=1)
        ru = cp.sum(cp.abs(Zu), axis=1)
        if Zu0 is not None:
            ru = ru + cp.sum(cp.abs(Zu0), axis=1)
        return cp.max(cp.hstack([rx, ru]))

    def h2sq_z(self, sw, se):
        Zx, Zu, Zu0 = self.z_blocks(sw, se)
        out = cp.sum_squares(Zx) + cp.sum_squares(Zu)
        if Zu0 is not None:
            out = out + cp.sum_squares(Zu0)
        return out

    def l1_phi_xe(self):
        return cp.max(cp.sum(cp.abs(self.Xe), axis=1))

    def l1_phi_xw_h(self):
        return cp.max(cp.sum(cp.abs(self.Xw @ self.kH), axis=1))

    def taps(self):
        """Numeric taps: dict of arrays shaped (T+1, rows, cols), index = delay (tap 0 included)."""
        T, n, m, p = self.T, self.n, self.m, self.p

        def split(M, rows, cols):
            out = np.zeros((T + 1, rows, cols))
            for t in range(1, T + 1):
                out[t] = M[:, (t - 1) * cols:t * cols]
            return out

        xw = split(self.Xw.value, n, n)
        xe = split(self.Xe.value, n, p)
        uw = split(self.Uw.value, m, n)
        ue = split(self.Ue.value, m, p)
        if self.feedthrough:
            ue[0] = self.D.value
        return dict(xw=xw, xe=xe, uw=uw, ue=ue)


# ----------------------------------------------------------------------------------------------
# Numeric norms of taps (independent of the CVXPY expressions)
# ----------------------------------------------------------------------------------------------

def l1_taps(F):
    """max_i sum_t sum_j |F(t)_ij| for F shaped (taps, rows, cols)."""
    return float(np.max(np.sum(np.abs(F), axis=(0, 2))))


def z_taps(s, taps, sw, se):
    Qh, Rh = sym_sqrt(s["Q"]), sym_sqrt(s["R"])
    H = s["H"]
    top = np.concatenate([Qh @ taps["xw"] @ H * sw, Qh @ taps["xe"] * se], axis=2)
    bot = np.concatenate([Rh @ taps["uw"] @ H * sw, Rh @ taps["ue"] * se], axis=2)
    return np.concatenate([top, bot], axis=1)


def recomputed_norms(s, taps, sw, se):
    Z = z_taps(s, taps, sw, se)
    return dict(
        z_l1=l1_taps(Z),
        z_h2_squared=float(np.sum(Z ** 2)),
        phi_xe_l1=l1_taps(taps["xe"]),
        phi_xw_h_l1=l1_taps(taps["xw"] @ s["H"]),
    )


def achievability_residual(s, taps):
    """Max abs residual of all four coefficient recursions (with Phi(0)=0 except Phi_ue(0)=D,
    and Phi(T+1)=0)."""
    A, B, C = s["A"], s["B"], s["C"]
    n = A.shape[0]
    pad = lambda F: np.concatenate([F, np.zeros((1,) + F.shape[1:])], axis=0)  # tap T+1 = 0
    xw, xe, uw, ue = (pad(taps[k]) for k in ("xw", "xe", "uw", "ue"))
    T1 = xw.shape[0] - 1  # = T+1
    res = [np.abs(xw[1] - np.eye(n)).max(), np.abs(xw[0]).max(), np.abs(xe[0]).max(),
           np.abs(uw[0]).max(),
           np.abs(xe[1] - B @ ue[0]).max(), np.abs(uw[1] - ue[0] @ C).max()]
    for t in range(1, T1):
        res.append(np.abs(xw[t + 1] - A @ xw[t] - B @ uw[t]).max())
        res.append(np.abs(xe[t + 1] - A @ xe[t] - B @ ue[t]).max())
        res.append(np.abs(uw[t + 1] - uw[t] @ A - ue[t] @ C).max())
        res.append(np.abs(xw[t + 1] - xw[t] @ A - xe[t] @ C).max())
    return float(max(res))


# ----------------------------------------------------------------------------------------------
# Closed-loop simulation check: realise K = Phi_ue - Phi_uw Phi_xw^-1 Phi_xe and compare the
# simulated state/input with the convolution x = Phi_xw H w + Phi_xe e, u = Phi_uw H w + Phi_ue e.
# ----------------------------------------------------------------------------------------------

def simulate_check(s, taps, steps=None, seed=0):
    A, B, C, H = s["A"], s["B"], s["C"], s["H"]
    n, m = B.shape
    p, nw = C.shape[0], H.shape[1]
    xw, xe, uw, ue = taps["xw"], taps["xe"], taps["uw"], taps["ue"]
    T = xw.shape[0] - 1
    L = steps or (2 * T + 10)
    rng = np.random.default_rng(seed)
    w = rng.standard_normal((L, nw))
    e = rng.standard_normal((L, p))
    x = np.zeros((L + 1, n))
    u = np.zeros((L, m))
    y = np.zeros((L, p))
    psi = np.zeros((L, n))  # psi = -Phi_xw^-1 Phi_xe y (controller internal state)
    for k in range(L):
        y[k] = C @ x[k] + e[k]
        # psi_k = -sum_{t>=2} Phi_xw(t) psi_{k+1-t} - sum_{t>=1} Phi_xe(t) y_{k+1-t}
        acc = np.zeros(n)
        for t in range(1, T + 1):
            j = k + 1 - t
            if j < 0:
                break
            acc -= xe[t] @ y[j]
            if t >= 2:
                acc -= xw[t] @ psi[j]
        psi[k] = acc
        # u_k = sum_{t>=0} Phi_ue(t) y_{k-t} + sum_{t>=1} Phi_uw(t) psi_{k-t}
        uk = ue[0] @ y[k]
        for t in range(1, T + 1):
            j = k - t
            if j < 0:
                break
            uk = uk + ue[t] @ y[j] + uw[t] @ psi[j]
        u[k] = uk
        x[k + 1] = A @ x[k] + B @ u[k] + H @ w[k]
    # Convolution prediction.
    Hw = w @ H.T
    xc = np.zeros((L + 1, n))
    uc = np.zeros((L, m))
    for k in range(L + 1):
        for t in range(1, T + 1):
            j = k - t
            if j < 0:
                break
            xc[k] += xw[t] @ Hw[j] + xe[t] @ e[j]
    for k in range(L):
        uc[k] = ue[0] @ e[k]
        for t in range(1, T + 1):
            j = k - t
            if j < 0:
                break
            uc[k] += uw[t] @ Hw[j] + ue[t] @ e[j]
    scale = max(1.0, np.abs(xc).max(), np.abs(uc).max())
    return float(max(np.abs(x - xc).max(), np.abs(u - uc).max()) / scale)


# ----------------------------------------------------------------------------------------------
# Solving
# ----------------------------------------------------------------------------------------------

SOLVER_OPTS = dict(solver=cp.CLARABEL)


def finite_or_none(v):
    return float(v) if v is not None and math.isfinite(float(v)) else None


def solve(prob):
    t0 = time.perf_counter()
    prob.solve(**SOLVER_OPTS)
    wall = time.perf_counter() - t0
    st = prob.solver_stats
    return dict(status=prob.status, wall_time_s=wall,
                solve_time_s=float(st.solve_time) if st.solve_time is not None else None,
                iterations=int(st.num_iters) if st.num_iters is not None else None)


def nominal_problem(s, T, feedthrough, objective, alpha=None, constraints="full", keep_taps=False):
    mdl = Model(s, T, feedthrough, constraints)
    sw, se = s["eps_w"], s["eps_e"]
    if objective == "l1":
        obj = mdl.l1_z(sw, se)
    elif objective == "h2_squared":
        obj = mdl.h2sq_z(sw, se)
    elif objective == "phi_xe_l1":
        obj = mdl.l1_phi_xe()
    else:
        raise ValueError(objective)
    cons = list(mdl.constraints)
    if alpha is not None:
        cons.append(mdl.l1_phi_xe() <= alpha)
    t_build = time.perf_counter()
    prob = cp.Problem(cp.Minimize(obj), cons)
    info = solve(prob)
    info["wall_time_s"] += time.perf_counter() - t_build - info["wall_time_s"]
    entry = dict(system=s["name"], horizon=T, feedthrough=feedthrough, objective=objective,
                 parameters=dict(eps_w=sw, eps_e=se), constraint_set=constraints,
                 optimal_value=finite_or_none(prob.value), **info)
    if alpha is not None:
        entry["parameters"]["phi_xe_l1_max"] = alpha
    if prob.status in ("optimal", "optimal_inaccurate"):
        taps = mdl.taps()
        entry.update(recomputed_norms(s, taps, sw, se))
        entry["achievability_residual"] = achievability_residual(s, taps)
        entry["sim_check_rel_err"] = simulate_check(s, taps)
        if keep_taps:
            entry["taps"] = {k: v.tolist() for k, v in taps.items()}
    return entry


class RobustModel:
    """Robust waypoint program of Section 4.3 at a fixed gamma (a CVXPY Parameter, DPP)."""

    def __init__(self, s, T, feedthrough, objective, constraints="full", phase1=False):
        P = ROBUST
        self.mdl = mdl = Model(s, T, feedthrough, constraints)
        self.gamma = cp.Parameter(nonneg=True, name="gamma", value=1.0)
        a = cp.Variable(nonneg=True, name="l1_phi_xw_h")  # epigraph of l1(Phi_xw H)
        b = cp.Variable(nonneg=True, name="l1_phi_xe")    # epigraph of l1(Phi_xe)
        cons = list(mdl.constraints)
        cons += [mdl.l1_phi_xw_h() <= a, mdl.l1_phi_xe() <= b]
        cons += [(P["S"] + P["R0"] / P["r"]) * b + (P["delta_ref"] / P["r"]) * a
                 + P["r_ref"] / P["r"] <= 1]
        lhs2 = P["delta_ref"] * a + P["r_ref"] + P["R0"] - (self.gamma - P["S"] * self.gamma * b)
        if phase1:
            # min over Phi of  delta a + r_ref + R0 - gamma (1 - S b): gamma is feasible iff <= 0.
            slack = cp.Variable(name="slack")
            cons += [lhs2 <= slack]
            obj = slack
        else:
            cons += [lhs2 <= 0]
            if objective == "l1":
                obj = mdl.l1_z(P["delta_ref"], self.gamma)
            elif objective == "h2_squared":
                obj = mdl.h2sq_z(P["delta_ref"], self.gamma)
            else:
                raise ValueError(objective)
        self.prob = cp.Problem(cp.Minimize(obj), cons)
        assert self.prob.is_dcp(dpp=True)
        self.s, self.T, self.feedthrough, self.objective = s, T, feedthrough, objective

    def solve_at(self, gamma):
        self.gamma.value = gamma
        info = solve(self.prob)
        info["value"] = finite_or_none(self.prob.value)
        return info

    def norms(self):
        taps = self.mdl.taps()
        out = recomputed_norms(self.s, taps, ROBUST["delta_ref"], float(self.gamma.value))
        out["achievability_residual"] = achievability_residual(self.s, taps)
        return out, taps


def robust_constraint_values(phi_xe_l1, phi_xw_h_l1, gamma):
    P = ROBUST
    c1 = (P["S"] + P["R0"] / P["r"]) * phi_xe_l1 + (P["delta_ref"] / P["r"]) * phi_xw_h_l1 \
        + P["r_ref"] / P["r"]
    c2 = P["delta_ref"] * phi_xw_h_l1 + P["r_ref"] + P["R0"] - gamma * (1 - P["S"] * phi_xe_l1)
    return dict(robustness_lhs=c1, gamma_constraint_lhs_minus_rhs=c2)


def gamma_min_search(s, T, feedthrough, rel_tol=1e-6, log=print):
    """Smallest gamma for which the robust program is feasible: bisection on the sign of the
    phase-1 value v(gamma) = min_Phi [delta a + r_ref + R0 - gamma (1 - S b)], cross-checked by
    Dinkelbach's iteration on the ratio (delta a + r_ref + R0) / (1 - S b)."""
    P = ROBUST
    rm = RobustModel(s, T, feedthrough, "phase1", phase1=True)
    evals = []
    t0 = time.perf_counter()
    solver_time = 0.0

    def v(g):
        nonlocal solver_time
        info = rm.solve_at(g)
        solver_time += info["solve_time_s"] or 0.0
        evals.append(dict(gamma=g, phase1_value=info["value"], status=info["status"]))
        if info["status"] not in ("optimal", "optimal_inaccurate"):
            raise RuntimeError(f"phase-1 solve failed at gamma={g}: {info['status']}")
        return info["value"]

    # gamma > r_ref + R0 always (the left side is at least that much); bracket from above.
    lo = P["r_ref"] + P["R0"]
    hi = 2 * lo
    while v(hi) > 0:
        lo, hi = hi, 2 * hi
        if hi > 1e6:
            raise RuntimeError("no feasible gamma found")
    n_bisect = 0
    while (hi - lo) > rel_tol * hi:
        mid = 0.5 * (lo + hi)
        if v(mid) <= 0:
            hi = mid
        else:
            lo = mid
        n_bisect += 1
    bisect_time = time.perf_counter() - t0
    # Dinkelbach cross-check.
    g = hi
    dink = []
    for _ in range(10):
        val = v(g)
        norms, _ = rm.norms()
        a, b = norms["phi_xw_h_l1"], norms["phi_xe_l1"]
        g_new = (P["delta_ref"] * a + P["r_ref"] + P["R0"]) / (1 - P["S"] * b)
        dink.append(dict(gamma=g, phase1_value=val, next_gamma=g_new))
        if abs(g_new - g) <= 1e-9 * g:
            g = g_new
            break
        g = g_new
    log(f"  gamma_min {s['name']} T={T} ft={feedthrough}: bisection {hi:.9g} "
        f"(bracket [{lo:.9g}, {hi:.9g}]), Dinkelbach {g:.12g}")
    return dict(system=s["name"], horizon=T, feedthrough=feedthrough,
                parameters=dict(ROBUST), gamma_min=hi, bracket=[lo, hi], rel_tol=rel_tol,
                gamma_min_dinkelbach=g, dinkelbach_iterations=dink,
                bisection_steps=n_bisect, num_solves=len(evals),
                total_solve_wall_time_s=time.perf_counter() - t0,
                bisection_wall_time_s=bisect_time,
                total_solver_time_s=solver_time, evaluations=evals)


def gamma_search(s, T, feedthrough, objective, gamma_min, log=print):
    """min over gamma of the robust objective: a grid geometric in (gamma/gamma_min - 1) plus a
    golden-section refinement around the best grid point."""
    rm = RobustModel(s, T, feedthrough, objective)
    evals = []
    t0 = time.perf_counter()
    solver_time = 0.0

    def f(g):
        nonlocal solver_time
        info = rm.solve_at(g)
        solver_time += info["solve_time_s"] or 0.0
        ok = info["status"] in ("optimal", "optimal_inaccurate")
        val = info["value"] if ok else math.inf
        evals.append(dict(gamma=g, objective=val if ok else None, status=info["status"]))
        return val

    offsets = [1e-5, 1e-4, 3e-4, 1e-3, 3e-3, 1e-2, 2e-2, 5e-2, 0.1, 0.15, 0.2, 0.3, 0.5, 0.75,
               1.0, 1.5, 2.0, 3.0, 5.0, 10.0]
    grid = [gamma_min * (1 + d) for d in offsets]
    vals = [f(g) for g in grid]
    i = int(np.argmin(vals))
    a = grid[i - 1] if i > 0 else gamma_min * (1 + 1e-7)
    b = grid[i + 1] if i + 1 < len(grid) else grid[i] * 2
    invphi = (math.sqrt(5) - 1) / 2
    c = b - invphi * (b - a)
    d = a + invphi * (b - a)
    fc, fd = f(c), f(d)
    while (b - a) > 1e-6 * b:
        if fc <= fd:
            b, d, fd = d, c, fc
            c = b - invphi * (b - a)
            fc = f(c)
        else:
            a, c, fc = c, d, fd
            d = a + invphi * (b - a)
            fd = f(d)
    best = min(evals, key=lambda r: r["objective"] if r["objective"] is not None else math.inf)
    # Re-solve at the best gamma to record the norms of its response.
    info = rm.solve_at(best["gamma"])
    solver_time += info["solve_time_s"] or 0.0
    norms, _ = rm.norms()
    total = time.perf_counter() - t0
    log(f"  gamma search {s['name']} T={T} ft={feedthrough} {objective}: best gamma "
        f"{best['gamma']:.9g} objective {best['objective']:.10g} ({len(evals) + 1} solves, "
        f"{total:.1f} s)")
    return dict(system=s["name"], horizon=T, feedthrough=feedthrough, objective=objective,
                parameters=dict(ROBUST), gamma_min=gamma_min,
                best_gamma=best["gamma"], best_objective=best["objective"],
                best_status=info["status"], **norms,
                **robust_constraint_values(norms["phi_xe_l1"], norms["phi_xw_h_l1"],
                                           best["gamma"]),
                num_solves=len(evals) + 1, total_wall_time_s=total, total_solver_time_s=solver_time,
                evaluations=evals)


def robust_fixed(s, T, feedthrough, objective, gamma, constraints="full"):
    rm = RobustModel(s, T, feedthrough, objective, constraints)
    t0 = time.perf_counter()
    info = rm.solve_at(gamma)
    info["wall_time_s"] = time.perf_counter() - t0
    entry = dict(system=s["name"], horizon=T, feedthrough=feedthrough, objective=objective,
                 parameters=dict(ROBUST, gamma=gamma), constraint_set=constraints,
                 optimal_value=info.pop("value"), **info)
    if info["status"] in ("optimal", "optimal_inaccurate"):
        norms, taps = rm.norms()
        entry.update(norms)
        entry.update(robust_constraint_values(norms["phi_xe_l1"], norms["phi_xw_h_l1"], gamma))
        entry["sim_check_rel_err"] = simulate_check(s, taps)
    return entry


# ----------------------------------------------------------------------------------------------
# Infinite-horizon LQG
# ----------------------------------------------------------------------------------------------

def lqg_costs(s):
    """Steady-state E[x'Qx + u'Ru] with w ~ N(0, eps_w^2 I) through H and e ~ N(0, eps_e^2 I),
    for the predictor controller u_k = K xhat_{k|k-1} (strictly proper) and the current-estimate
    controller u_k = K xhat_{k|k} (feedthrough), by a closed-loop Lyapunov equation; cross-checked
    against the separation formula tr(P W) + tr(K'(R + B'PB)K Sigma_est)."""
    A, B, C, H, Q, R = (s[k] for k in ("A", "B", "C", "H", "Q", "R"))
    n, m = B.shape
    p = C.shape[0]
    W = s["eps_w"] ** 2 * H @ H.T
    V = s["eps_e"] ** 2 * np.eye(p)
    P = sla.solve_discrete_are(A, B, Q, R)
    K = -np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    Sig = sla.solve_discrete_are(A.T, C.T, W, V)            # prior (predicted) error covariance
    Lc = Sig @ C.T @ np.linalg.inv(C @ Sig @ C.T + V)       # measurement-update gain
    Sig_post = Sig - Lc @ C @ Sig
    dare_res_c = np.abs(A.T @ P @ A - P + Q - A.T @ P @ B @ np.linalg.solve(
        R + B.T @ P @ B, B.T @ P @ A)).max()
    dare_res_f = np.abs(A @ Sig @ A.T - Sig + W - A @ Sig @ C.T @ np.linalg.solve(
        C @ Sig @ C.T + V, C @ Sig @ A.T)).max()
    out = {}
    # Predictor: state [x; xp], xp = xhat_{k|k-1};  u = K xp;
    # xp+ = A xp + B u + A Lc (y - C xp)   (Lp = A Lc is the predictor gain)
    Lp = A @ Lc
    Acl = np.block([[A, B @ K], [Lp @ C, A + B @ K - Lp @ C]])
    G = np.block([[H, np.zeros((n, p))], [np.zeros((n, H.shape[1])), Lp]])
    Nz = sla.block_diag(s["eps_w"] ** 2 * np.eye(H.shape[1]), V)
    X = sla.solve_discrete_lyapunov(Acl, G @ Nz @ G.T)
    F = np.hstack([np.zeros((m, n)), K])
    cost_pred = float(np.trace(Q @ X[:n, :n]) + np.trace(R @ F @ X @ F.T))
    rho_pred = float(max(abs(np.linalg.eigvals(Acl))))
    # Current estimate: u = K xhat_{k|k} = K (xp + Lc (C x + e - C xp));
    # xp+ = (A + B K) xhat_{k|k}.
    F = np.hstack([K @ Lc @ C, K @ (np.eye(n) - Lc @ C)])
    Fe = K @ Lc
    M = A + B @ K
    Acl = np.block([[A + B @ K @ Lc @ C, B @ K @ (np.eye(n) - Lc @ C)],
                    [M @ Lc @ C, M @ (np.eye(n) - Lc @ C)]])
    G = np.block([[H, B @ Fe], [np.zeros((n, H.shape[1])), M @ Lc]])
    X = sla.solve_discrete_lyapunov(Acl, G @ Nz @ G.T)
    cost_cur = float(np.trace(Q @ X[:n, :n]) + np.trace(R @ F @ X @ F.T)
                     + np.trace(R @ Fe @ V @ Fe.T))
    rho_cur = float(max(abs(np.linalg.eigvals(Acl))))
    Gam = K.T @ (R + B.T @ P @ B) @ K
    out = dict(
        predictor_cost=cost_pred,
        current_estimate_cost=cost_cur,
        predictor_cost_separation_formula=float(np.trace(P @ W) + np.trace(Gam @ Sig)),
        current_estimate_cost_separation_formula=float(np.trace(P @ W) + np.trace(Gam @ Sig_post)),
        closed_loop_spectral_radius_predictor=rho_pred,
        closed_loop_spectral_radius_current_estimate=rho_cur,
        dare_residual_control=float(dare_res_c), dare_residual_filter=float(dare_res_f),
        K_lqr=K.tolist(), kalman_measurement_gain=Lc.tolist(),
    )
    return out


# ----------------------------------------------------------------------------------------------
# Driver
# ----------------------------------------------------------------------------------------------

def versions():
    return dict(python=platform.python_version(), numpy=np.__version__, scipy=scipy.__version__,
                cvxpy=cp.__version__, clarabel=clarabel.__version__,
                machine=f"{platform.system()} {platform.machine()}, {os.cpu_count()} cpus")


def header(kind, systems):
    return dict(schema_version=SCHEMA_VERSION, kind=kind,
                generator="tools/reference/sls_reference.py", versions=versions(),
                conventions="docs/CONVENTIONS.md (taps 1..T, Phi_ue(0)=D iff feedthrough, "
                            "Phi(T+1)=0; l1 = max row sum over all taps; h2_squared = sum of "
                            "squared entries over all taps)",
                solver=dict(name="CLARABEL via CVXPY", settings="defaults"),
                systems={name: sys_json(SYSTEMS[name]) for name in systems})


def write(path, obj):
    with open(path, "w") as fh:
        json.dump(obj, fh, indent=1, allow_nan=False)
        fh.write("\n")
    print(f"wrote {path} ({os.path.getsize(path)} bytes)", flush=True)


def check(cond, msg, failures):
    if not cond:
        failures.append(msg)
        print("CHECK FAILED:", msg, flush=True)


def run(out_dir, quick=False):
    os.makedirs(out_dir, exist_ok=True)
    failures = []
    log = lambda *a: print(*a, flush=True)
    t_all = time.perf_counter()

    def verify(e, tol_sim=1e-8):
        check(e["status"] == "optimal", f"{e['system']} T={e['horizon']} {e['objective']} "
                                        f"status {e['status']}", failures)
        if "z_l1" in e and e["objective"] in ("l1", "h2_squared"):
            rec = e["z_l1"] if e["objective"] == "l1" else e["z_h2_squared"]
            check(abs(rec - e["optimal_value"]) <= 1e-6 * max(1, abs(rec)),
                  f"recomputed objective {rec} vs solver {e['optimal_value']}", failures)
        if "achievability_residual" in e:
            check(e["achievability_residual"] < 1e-7,
                  f"achievability residual {e['achievability_residual']}", failures)
        if "sim_check_rel_err" in e:
            check(e["sim_check_rel_err"] < tol_sim,
                  f"simulation mismatch {e['sim_check_rel_err']}", failures)

    # ---------------- paper-waypoint nominal ----------------
    s = SYSTEMS["paper-waypoint"]
    problems = []
    Ts = [10, 20] if quick else [10, 20, 50, 200]
    for T in Ts:
        for ft in (False, True):
            for obj in ("l1", "h2_squared"):
                e = nominal_problem(s, T, ft, obj)
                verify(e)
                problems.append(e)
                log(f"paper-waypoint T={T} ft={ft} {obj}: {e['optimal_value']:.10g} "
                    f"[{e['status']}, {e['wall_time_s']:.2f} s, sim {e['sim_check_rel_err']:.1e}]")
    # Minimum l1(Phi_xe) and the H2 problem under a bound on it.
    constrained = []
    for T in ([20] if quick else [20, 200]):
        for ft in (False, True):
            emin = nominal_problem(s, T, ft, "phi_xe_l1")
            verify(emin)
            constrained.append(emin)
            h2 = next(p for p in problems if p["horizon"] == T and p["feedthrough"] == ft
                      and p["objective"] == "h2_squared")
            log(f"paper-waypoint T={T} ft={ft}: min l1(Phi_xe) {emin['optimal_value']:.8g}, "
                f"unconstrained H2 has l1(Phi_xe) {h2['phi_xe_l1']:.8g}")
            lo, hi_ = emin["optimal_value"], h2["phi_xe_l1"]
            # Two binding bounds between the smallest achievable l1(Phi_xe) and the value of the
            # unconstrained H2 optimum (3 significant digits), and one infeasible bound.
            alphas = [float(f"{lo + th * (hi_ - lo):.3g}") for th in (0.25, 0.5)]
            for alpha in alphas + [float(f"{0.9 * lo:.3g}")]:
                e = nominal_problem(s, T, ft, "h2_squared", alpha=alpha)
                if alpha < lo:
                    check(e["status"] == "infeasible", f"alpha {alpha} < min should be "
                                                       f"infeasible: {e['status']}", failures)
                else:
                    verify(e)
                    check(abs(e["phi_xe_l1"] - alpha) <= 1e-6 * alpha,
                          f"bound {alpha} not active: {e['phi_xe_l1']}", failures)
                    check(e["optimal_value"] >= h2["optimal_value"], "constrained below free",
                          failures)
                constrained.append(e)
                log(f"   H2 s.t. l1(Phi_xe) <= {alpha}: {e['optimal_value']} "
                    f"[{e['status']}] l1(Phi_xe)={e.get('phi_xe_l1')}")
    # Redundant vs minimal constraint set must agree.
    redundancy = []
    for T in (20, 50):
        for ft in (False, True):
            for obj in ("l1", "h2_squared"):
                e = nominal_problem(s, T, ft, obj, constraints="minimal")
                full = next(p for p in problems if p["horizon"] == T and p["feedthrough"] == ft
                            and p["objective"] == obj) if T in Ts else None
                if full is not None:
                    d = abs(e["optimal_value"] - full["optimal_value"])
                    check(d <= 1e-6 * full["optimal_value"], f"full vs minimal {d}", failures)
                    redundancy.append(dict(horizon=T, feedthrough=ft, objective=obj,
                                           full=full["optimal_value"], minimal=e["optimal_value"]))
    # Negative control: the paper's printed column index gives a response that the realised
    # controller does not reproduce (so the simulation check has teeth).
    negative = []
    for ft in (False, True):
        e = nominal_problem(s, 20, ft, "h2_squared", constraints="paper-printed-index")
        check(e["sim_check_rel_err"] > 1e-2, "printed-index response unexpectedly achievable",
              failures)
        e["note"] = ("NOT a reference value: column equations written with the paper's printed "
                     "Phi_xe(k+1) C; the response is not achievable (see sim_check_rel_err)")
        negative.append(e)
        log(f"negative control (paper-printed index) T=20 ft={ft}: value {e['optimal_value']:.8g}, "
            f"sim mismatch {e['sim_check_rel_err']:.2f}")
    # Feedthrough can only help.
    for T in Ts:
        for obj in ("l1", "h2_squared"):
            sp_ = next(p for p in problems if p["horizon"] == T and not p["feedthrough"]
                       and p["objective"] == obj)
            ft_ = next(p for p in problems if p["horizon"] == T and p["feedthrough"]
                       and p["objective"] == obj)
            check(ft_["optimal_value"] <= sp_["optimal_value"] * (1 + 1e-7),
                  f"feedthrough worse T={T} {obj}", failures)
    # No LQG reference for paper-waypoint: H = -C^T excites only the positions, so (A, H) is not
    # stabilisable and the Kalman DARE has no stabilising solution (the infimum is not attained).
    doc = header("nominal", ["paper-waypoint"])
    doc["problems"] = problems
    doc["phi_xe_constrained_problems"] = constrained
    doc["redundant_vs_minimal_constraint_set"] = redundancy
    doc["negative_control_paper_printed_index"] = negative
    write(os.path.join(out_dir, "nominal_paper_waypoint.json"), doc)

    # Debug case with taps.
    dbg = [nominal_problem(s, 10, ft, obj, keep_taps=True)
           for ft in (False, True) for obj in ("l1", "h2_squared")]
    for e in dbg:
        verify(e)
    doc = header("nominal_with_taps", ["paper-waypoint"])
    doc["problems"] = dbg
    doc["taps_layout"] = ("taps[k][t] is the (rows x cols) coefficient of z^-t of Phi_k, "
                          "t = 0..T (t = 0 is zero except ue[0] = D)")
    write(os.path.join(out_dir, "paper_waypoint_T10_taps.json"), doc)

    # ---------------- di-full and random-3 ----------------
    lqg_summary = {}
    for name in ("di-full", "random-3"):
        s = SYSTEMS[name]
        lqg = lqg_costs(s)
        check(abs(lqg["predictor_cost"] - lqg["predictor_cost_separation_formula"])
              <= 1e-8 * lqg["predictor_cost"], f"{name} predictor Lyapunov vs formula", failures)
        check(abs(lqg["current_estimate_cost"] - lqg["current_estimate_cost_separation_formula"])
              <= 1e-8 * lqg["current_estimate_cost"], f"{name} current Lyapunov vs formula",
              failures)
        log(f"{name} LQG: predictor {lqg['predictor_cost']:.12g}  current "
            f"{lqg['current_estimate_cost']:.12g}")
        problems = []
        for T in ([5, 10, 20, 50] if quick else [5, 10, 20, 50, 100]):
            for ft in (False, True):
                for obj in ("h2_squared", "l1"):
                    if T < 20 and obj == "l1":
                        continue  # short horizons only to show the H2 -> LQG convergence
                    e = nominal_problem(s, T, ft, obj)
                    verify(e, tol_sim=1e-6)
                    if obj == "h2_squared":
                        ref = lqg["current_estimate_cost"] if ft else lqg["predictor_cost"]
                        e["lqg_reference_cost"] = ref
                        e["gap_to_lqg"] = e["optimal_value"] - ref
                        e["relative_gap_to_lqg"] = (e["optimal_value"] - ref) / ref
                        check(e["optimal_value"] >= ref * (1 - 1e-6),
                              f"{name} FIR below LQG T={T} ft={ft}", failures)
                    problems.append(e)
                    extra = (f" gap {e['relative_gap_to_lqg']:.3e}" if obj == "h2_squared" else "")
                    log(f"{name} T={T} ft={ft} {obj}: {e['optimal_value']:.10g} "
                        f"[{e['status']}, {e['wall_time_s']:.2f} s, "
                        f"sim {e['sim_check_rel_err']:.1e}]{extra}")
        doc = header("nominal", [name])
        doc["problems"] = problems
        doc["lqg"] = lqg
        lqg_summary[name] = dict(lqg=lqg, gaps=[(p["horizon"], p["feedthrough"],
                                                p["relative_gap_to_lqg"]) for p in problems
                                               if p["objective"] == "h2_squared"])
        write(os.path.join(out_dir, f"nominal_{name.replace('-', '_')}.json"), doc)

    # ---------------- robust waypoint ----------------
    s = SYSTEMS["paper-waypoint"]
    robust = dict(fixed_gamma=[], gamma_min=[], gamma_search=[], infeasible=[])
    # At T = 20 the robustness constraint alone is infeasible (min l1(Phi_xe) = 5.68 > 3.17):
    # every gamma is infeasible.
    for ft in (False, True):
        for obj in ("l1", "h2_squared"):
            e = robust_fixed(s, 20, ft, obj, 1.0)
            check(e["status"] == "infeasible", f"robust T=20 expected infeasible: {e['status']}",
                  failures)
            e["note"] = "robustness constraint infeasible at this horizon (for every gamma)"
            robust["infeasible"].append(e)
    for T in ([50] if quick else [50, 200]):
        for ft in (False, True):
            gm = gamma_min_search(s, T, ft, log=log)
            check(abs(gm["gamma_min"] - gm["gamma_min_dinkelbach"]) <= 2e-6 * gm["gamma_min"],
                  "bisection vs Dinkelbach", failures)
            robust["gamma_min"].append(gm)
            for obj in ("l1", "h2_squared"):
                for g in (0.4, 0.6, 1.0):
                    e = robust_fixed(s, T, ft, obj, g)
                    if g < gm["gamma_min"]:
                        check(e["status"] == "infeasible", f"gamma {g} < gamma_min feasible?",
                              failures)
                    else:
                        verify(e, tol_sim=1e-6)
                    robust["fixed_gamma"].append(e)
                    log(f"  robust T={T} ft={ft} {obj} gamma={g}: {e['optimal_value']} "
                        f"[{e['status']}]")
                gs = gamma_search(s, T, ft, obj, gm["gamma_min"], log=log)
                robust["gamma_search"].append(gs)
    doc = header("robust_waypoint", ["paper-waypoint"])
    doc.update(robust)
    write(os.path.join(out_dir, "robust_paper_waypoint.json"), doc)

    # ---------------- timings ----------------
    timing = {}
    if not quick:
        s = SYSTEMS["paper-waypoint"]
        walls, solver = [], []
        for _ in range(5):
            e = nominal_problem(s, 200, False, "l1")
            walls.append(e["wall_time_s"])
            solver.append(e["solve_time_s"])
        timing["nominal_l1_paper_waypoint_T200_strictly_proper"] = dict(
            median_wall_time_s=statistics.median(walls),
            median_solver_time_s=statistics.median(solver), wall_times_s=walls,
            solver_times_s=solver,
            note="wall = CVXPY problem construction + canonicalisation + Clarabel solve")
        timing["robust_gamma_searches"] = [
            dict(horizon=g["horizon"], feedthrough=g["feedthrough"], objective=g["objective"],
                 num_solves=g["num_solves"], total_wall_time_s=g["total_wall_time_s"],
                 total_solver_time_s=g["total_solver_time_s"]) for g in robust["gamma_search"]]
        timing["robust_gamma_min_bisections"] = [
            dict(horizon=g["horizon"], feedthrough=g["feedthrough"], num_solves=g["num_solves"],
                 total_wall_time_s=g["total_solve_wall_time_s"],
                 total_solver_time_s=g["total_solver_time_s"]) for g in robust["gamma_min"]]
    timing["total_script_time_s"] = time.perf_counter() - t_all
    doc = dict(schema_version=SCHEMA_VERSION, kind="timings", versions=versions(), **timing)
    write(os.path.join(out_dir, "timings.json"), doc)

    if failures:
        print(f"{len(failures)} CHECKS FAILED", file=sys.stderr)
        for f_ in failures:
            print("  ", f_, file=sys.stderr)
        return 1
    print(f"all checks passed ({time.perf_counter() - t_all:.0f} s)")
    return 0


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", required=True, help="output directory for the JSON fixtures")
    ap.add_argument("--quick", action="store_true", help="small horizons only (smoke test)")
    args = ap.parse_args()
    sys.exit(run(args.out, quick=args.quick))


if __name__ == "__main__":
    main()
