"""A controller round trip through python-control, and through the command line's files."""

import numpy as np
import pytest

import sightline
from conftest import optional, paper_waypoint


def _taps(a, b, c, d, steps):
    """taps[t] = coefficient of z^-t of x+ = a x + b u, y = c x + d u."""
    out = [d]
    x = b
    for _ in range(1, steps):
        out.append(c @ x)
        x = a @ x
    return np.array(out)


@pytest.fixture(scope="module")
def controller():
    A, B, C, H = paper_waypoint()
    return sightline.synthesize(A, B, C, H, horizon=40)


def test_round_trip_through_python_control(controller):
    """to_control() gives a StateSpace whose loop with the plant, closed in python-control,
    has the impulse response Phi_xe (e -> x) and Phi_ue (e -> u), and none after T."""
    control = optional("control", "SIGHTLINE_REQUIRE_CONTROL")
    k = controller.to_control()
    assert isinstance(k, control.StateSpace)
    assert k.dt == 1.0
    A, B, C, H = (np.asarray(m) for m in controller.plant)
    T = controller.horizon
    assert k.nstates == (4 + 2) * T and k.ninputs == 2 and k.noutputs == 2
    # The loop closed in python-control: G = P K maps K's input v to [C x; x]; the loop is
    # v = e + C x, i.e. positive feedback of the selector [I 0] around G.
    plant = control.ss(A, B, np.vstack([C, np.eye(4)]), np.zeros((6, 2)), 1.0)
    forward = control.series(k, plant)
    sel_y = control.ss([], [], [], np.hstack([np.eye(2), np.zeros((2, 4))]), 1.0)
    loop = control.feedback(forward, sel_y, sign=1)
    a, b, c, d = (np.asarray(m) for m in control.ssdata(loop))
    h = _taps(a, b, c, d, T + 12)
    hx = h[:, 2:, :]  # e -> x
    scale = max(1.0, np.abs(controller.phi_xe).max())
    assert np.abs(hx[: T + 1] - controller.phi_xe).max() < 1e-8 * scale
    assert np.abs(hx[T + 1 :]).max() < 1e-8 * scale  # FIR: nothing after T
    # And e -> C x + e = K's input: u = K v, so Phi_ue = K * (I + C Phi_xe) tap by tap.
    v = np.zeros((T + 1, 2, 2))
    v[0] = np.eye(2)
    v[1:] += np.einsum("ij,tjk->tik", C, controller.phi_xe[1:])
    kt = _taps(*(np.asarray(m) for m in control.ssdata(k)), T + 1)
    u = np.array([sum(kt[s] @ v[t - s] for s in range(t + 1)) for t in range(T + 1)])
    assert np.abs(u - controller.phi_ue).max() < 1e-8 * max(1.0, np.abs(controller.phi_ue).max())


def test_save_and_load_round_trip(tmp_path, controller):
    p = controller.save(tmp_path / "k.json")
    assert p.exists() and (tmp_path / "k.npz").exists()
    back = sightline.load(p)
    for name in ("phi_xw", "phi_xe", "phi_uw", "phi_ue"):
        assert np.array_equal(getattr(back, name), getattr(controller, name)), name
    f = np.load(tmp_path / "k.npz")
    for got, want in zip((f["A"], f["B"], f["C"], f["D"]), controller.realisation()):
        assert np.array_equal(got, want)
    assert np.array_equal(f["phi_xe"], controller.phi_xe)
    with pytest.raises(sightline.BadInput):
        controller.save(tmp_path / "k.json")  # exists, no force
    controller.save(tmp_path / "k.json", force=True)


def test_load_rejects_a_corrupt_file_naming_the_field(tmp_path, controller):
    import json

    p = controller.save(tmp_path / "k.json")
    f = json.loads(p.read_text())
    f["response"]["phi_xe"] = f["response"]["phi_xe"][:5]
    p.write_text(json.dumps(f))
    with pytest.raises(sightline.BadInput) as e:
        sightline.load(p)
    assert "phi_xe" in str(e.value)


def test_cli_reads_what_python_saved(cli, tmp_path):
    A, B, C, H = paper_waypoint()
    k = sightline.synthesize(
        A, B, C, H, robust={"slope": 0.25, "r0": 0.05, "radius": 1.0, "delta_ref": 0.01,
                            "r_ref": 0.05, "tracking_states": [0, 2]}, horizon=60,
    )
    p = k.save(tmp_path / "robust.json")
    code, out, err = cli("certify", p, "--json")
    assert code == 0, err
    mine = k.certify()
    assert out["certified"] == mine["certified"] is True
    assert out["certificate"]["gamma"] == pytest.approx(mine["certificate"]["gamma"], rel=1e-12)
    assert out["spec"] == mine["spec"]
