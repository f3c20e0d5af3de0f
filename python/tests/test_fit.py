"""fit_error_model: R0 and the slope of Proposition 3.2 recomputed here from the same data,
and the automatic radius rule's choice checked against its own candidates."""

import numpy as np
import pytest

import sightline
from conftest import paper_waypoint


def _data(seed=0):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1, 1, size=(30, 2))
    err = lambda p: 0.01 * np.sin(3 * p) + 0.002  # noqa: E731 (a slope-bounded error)
    e = err(x)
    centers = np.repeat(np.arange(30), 6)
    s = x[centers] + rng.uniform(-0.4, 0.4, size=(centers.size, 2))
    return x, e, centers, s, err(s)


def _slope(x, e, centers, s, se, r):
    """Prop. 3.2 per ball, inf-norm: max_d max_j ||e_j - e_d|| / ||x_j - x_d|| over the samples
    of centre d within r of x_d."""
    best = 0.0
    for j, d in enumerate(centers):
        dist = np.abs(s[j] - x[d]).max()
        if 0 < dist <= r:
            best = max(best, np.abs(se[j] - e[d]).max() / dist)
    return best


def test_given_radius_matches_numpy():
    x, e, c, s, se = _data()
    m = sightline.fit_error_model(x, e, samples=(c, s, se), radius=0.3)
    assert m.radius == 0.3
    assert m.r0 == pytest.approx(np.abs(e).max(), rel=1e-15)
    assert m.slope == pytest.approx(_slope(x, e, c, s, se, 0.3), rel=1e-12)
    assert m.fit["slope_source"] == "samples"


def test_without_samples_the_slope_is_from_training_pairs():
    x, e, *_ = _data()
    m = sightline.fit_error_model(x, e, radius=0.5)
    pairs = 0.0
    for i in range(len(x)):
        for j in range(len(x)):
            d = np.abs(x[i] - x[j]).max()
            if 0 < d <= 0.5:
                pairs = max(pairs, np.abs(e[i] - e[j]).max() / d)
    assert m.slope == pytest.approx(pairs, rel=1e-12)
    assert m.fit["slope_source"] == "training_pairs"


def test_auto_radius_picks_the_smallest_gamma_min():
    A, B, C, H = paper_waypoint()
    x, e, c, s, se = _data()
    # Positions only: the waypoint plant's tracked states are p1, p2 (columns 0 and 2).
    states = np.zeros((30, 4))
    states[:, [0, 2]] = x
    samples = np.zeros((len(c), 4))
    samples[:, [0, 2]] = s
    m = sightline.fit_error_model(
        states, e, samples=(c, samples, se), tracking_states=[0, 2],
        system=(A, B, C, H), delta_ref=0.01, r_ref=0.05, horizon=40,
    )
    cands = m.fit["candidates"]
    assert [c_["radius"] for c_ in cands] == list(sightline.DEFAULT_RADIUS_CANDIDATES)
    feasible = [c_ for c_ in cands if c_["gamma_min"] is not None]
    assert feasible, cands
    best = min(feasible, key=lambda c_: c_["gamma_min"])
    assert m.radius == best["radius"]
    for c_ in cands:
        assert c_["slope"] == pytest.approx(_slope(x, e, c, s, se, c_["radius"]), rel=1e-12)
    # The model certifies a robust design of the same problem.
    k = sightline.synthesize(A, B, C, H, horizon=40, robust=m)
    assert k.certify()["certified"]
