"""synthesize: the same results as `sightline synth --json` for the same inputs, and responses
that satisfy the achievability equations recomputed here in numpy."""

import json

import numpy as np
import pytest

import sightline
from conftest import ROOT, paper_waypoint

# Keys of the report that are measured times, not results.
TIMINGS = {"solve_seconds", "solver_seconds", "source"}


def _results(report):
    return {k: v for k, v in report.items() if k not in TIMINGS}


def _close(a, b, path=""):
    """Equal JSON values, floats to 1e-9 relative (the same deterministic computation)."""
    if isinstance(a, dict):
        assert set(a) == set(b), f"{path}: keys {sorted(a)} != {sorted(b)}"
        for k in a:
            if k in TIMINGS or k in ("seconds", "time_seconds"):
                continue
            _close(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list):
        assert len(a) == len(b), f"{path}: lengths {len(a)} != {len(b)}"
        for i, (x, y) in enumerate(zip(a, b)):
            _close(x, y, f"{path}[{i}]")
    elif isinstance(a, float) or isinstance(b, float):
        assert a == pytest.approx(b, rel=1e-9, abs=1e-12), path
    else:
        assert a == b, path


@pytest.fixture(scope="module")
def nominal():
    A, B, C, H = paper_waypoint()
    return sightline.synthesize(A, B, C, H, objective="l1", horizon=200)


def test_nominal_l1_equals_the_cli_json(cli, nominal):
    code, out, err = cli("synth", ROOT / "examples/paper-waypoint.toml", "--json")
    assert code == 0, err
    _close(_results(nominal.report), _results(out))
    assert nominal.status == "optimal"
    assert nominal.objective == pytest.approx(out["objective"], rel=1e-9)


def test_config_file_equals_the_cli_json(cli):
    k = sightline.synthesize_config(ROOT / "examples/paper-waypoint-robust.toml")
    code, out, err = cli("synth", ROOT / "examples/paper-waypoint-robust.toml", "--json")
    assert code == 0, err
    # The search's per-point timings differ; everything else is the same computation.
    for p in k.report["search"] + out["search"]:
        p.pop("seconds", None)
    _close(_results(k.report), _results(out))
    assert k.gamma == pytest.approx(out["gamma"], rel=1e-12)


def test_robust_from_arrays_equals_the_config_file():
    A, B, C, H = paper_waypoint()
    model = sightline.ErrorModel(
        slope=0.25, r0=0.05, radius=1.0, delta_ref=0.01, r_ref=0.05
    )
    k = sightline.synthesize(A, B, C, H, robust=model)
    f = sightline.synthesize_config(ROOT / "examples/paper-waypoint-robust.toml")
    assert k.gamma == pytest.approx(f.gamma, rel=1e-9)
    assert k.objective == pytest.approx(f.objective, rel=1e-9)
    cert = k.certify()
    assert cert["certified"] and cert["spec_source"] == "stored_in_file"
    assert cert["certificate"]["gamma"] == pytest.approx(k.report["certificate"]["gamma"], rel=1e-12)


def test_responses_are_achievable_recomputed_in_numpy(nominal):
    """Phi_xw(1) = I, Phi_xw(t+1) = A Phi_xw(t) + B Phi_uw(t), Phi_xe(t+1) = A Phi_xe(t) +
    B Phi_ue(t) with Phi_xe(1) = B Phi_ue(0), and Phi(T+1) = 0 (docs/CONVENTIONS.md)."""
    A, B, C, H = paper_waypoint()
    k = nominal
    xw, xe, uw, ue = k.phi_xw, k.phi_xe, k.phi_uw, k.phi_ue
    T = k.horizon
    assert xw.shape == (T + 1, 4, 4) and xe.shape == (T + 1, 4, 2)
    assert uw.shape == (T + 1, 2, 4) and ue.shape == (T + 1, 2, 2)
    assert xw.flags["C_CONTIGUOUS"] and xw.dtype == np.float64
    assert np.abs(xw[0]).max() == 0 and np.abs(xe[0]).max() == 0
    assert np.abs(xw[1] - np.eye(4)).max() < 1e-9
    for t in range(1, T):
        assert np.abs(xw[t + 1] - (A @ xw[t] + B @ uw[t])).max() < 1e-6
        assert np.abs(xe[t + 1] - (A @ xe[t] + B @ ue[t])).max() < 1e-6
    assert np.abs(A @ xw[T] + B @ uw[T]).max() < 1e-6
    # Right achievability with the measurement: Phi_xw(t+1) = Phi_xw(t) A + Phi_xe(t) C.
    for t in range(1, T):
        assert np.abs(xw[t + 1] - (xw[t] @ A + xe[t] @ C)).max() < 1e-6
    # The objective is the L1 norm of the weighted response (Q = R = I, eps = 1):
    # the largest row sum of |[Phi_xw H, Phi_xe; Phi_uw H, Phi_ue]| over all taps.
    top = np.concatenate([xw @ H, xe], axis=2)
    bottom = np.concatenate([uw @ H, ue], axis=2)
    z = np.concatenate([top, bottom], axis=1)
    l1 = np.abs(z).sum(axis=(0, 2)).max()
    assert l1 == pytest.approx(k.objective, rel=1e-6)


def test_h2_objective_is_the_squared_frobenius_sum():
    A = np.array([[1.0, 0.2], [0.0, 1.0]])
    B = np.array([[0.0], [1.0]])
    C = np.array([[1.0, 0.0]])
    k = sightline.synthesize(A, B, C, objective="h2", horizon=30)
    z = np.concatenate(
        [np.concatenate([k.phi_xw, k.phi_xe], axis=2), np.concatenate([k.phi_uw, k.phi_ue], axis=2)],
        axis=1,
    )
    assert (z**2).sum() == pytest.approx(k.objective, rel=1e-6)


def test_feedthrough_puts_d_in_tap_zero():
    A, B, C, H = paper_waypoint()
    k = sightline.synthesize(A, B, C, H, horizon=20, feedthrough=True)
    ak, bk, ck, dk = k.realisation()
    assert k.feedthrough
    assert np.abs(dk - k.phi_ue[0]).max() == 0


def test_infeasible_bound_raises_infeasible_with_the_diagnosis():
    A, B, C, H = paper_waypoint()
    with pytest.raises(sightline.Infeasible) as e:
        sightline.synthesize(A, B, C, H, horizon=20, phi_xe_l1_max=1e-3)
    assert isinstance(e.value, sightline.SightlineError)
    report = json.loads(e.value.report_json)
    assert report["status"] == "infeasible"
    assert report["diagnosis"] and report["diagnosis"] in str(e.value)


def test_time_limit_raises_not_solved():
    A, B, C, H = paper_waypoint()
    with pytest.raises(sightline.NotSolved) as e:
        sightline.synthesize(A, B, C, H, horizon=200, solver={"max_iter": 2})
    assert json.loads(e.value.report_json)["status"] not in ("optimal", "infeasible")
