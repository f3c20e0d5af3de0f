"""The visual-odometry map of a `reproduce dashboard --map vo` run, loaded from its output
directory (`vo_map.json`) and applied to numpy frames.

The run localises its own database frames (the training data `x_d`: one pose every 1/n of the
reference loop) and records how many it localised (`data.training_samples` of `results.json`)
and their largest error (`data.train_max_abs`). Here the same frames are rendered again through
`sightline.render` from poses computed in this file (the loop of the default town: radius 40 m,
centre (0, 40 m)), localised by `map.predict`, and compared with both records and with the true
positions."""

import json
import math

import numpy as np
import pytest

import sightline

N = 40  # database frames
TINY = f"""
[map]
kind = "vo"
[map.vo]
database_frames = {N}
profile_frames_per_pose = 1
profile_radius = 4.0
[map.vo.localisation.orb]
n_features = 1000
[camera]
width = 240
height = 180
[error_model]
radius = 0.01875
test_points = 8
[synthesis]
horizon = 30
[rollouts]
count = 1
steps = 20
[output]
contact_sheet_frames = 0
"""


@pytest.fixture(scope="module")
def vo_run(cli, tmp_path_factory):
    d = tmp_path_factory.mktemp("vo")
    (d / "tiny.toml").write_text(TINY)
    code, _, err = cli("reproduce", "dashboard", "--config", d / "tiny.toml", "--out", d / "run")
    assert code in (0, 1), err  # 1: a certificate violation is a result, not a failure here
    return d / "run"


def database_pose(i, n, metres_per_unit):
    """Pose i of n on the default loop (metres, degrees), as the run's database places it: state
    units first (centre (0, 1), radius 1 at 40 m per unit), heading along the tangent."""
    radius, centre_y = 40.0 / metres_per_unit, 40.0 / metres_per_unit
    phi = 2.0 * math.pi * i / n
    s, c = math.sin(phi), math.cos(phi)
    v = 2.0 * math.pi * radius / (200 * 0.1)  # period 200 steps of dt = 0.1
    x, y = radius * s, centre_y - radius * c
    return x * metres_per_unit, y * metres_per_unit, math.degrees(math.atan2(v * s, v * c)), (x, y)


def test_vo_map_matches_the_runs_own_localisation(vo_run):
    results = json.loads((vo_run / "results.json").read_text())
    m = sightline.load_map(vo_run)
    assert m.kind == "vo" and m.image_shape == (180, 240) and m.output_dim == 2
    assert m.metres_per_unit == 40.0
    localised, worst, failures = 0, 0.0, 0
    for i in range(N):
        xm, ym, yaw, truth = database_pose(i, N, m.metres_per_unit)
        rgb, _ = sightline.render(xm, ym, yaw, width=240, height=180)
        p = m.predict(rgb)
        if isinstance(p, sightline.Failure):
            assert p.kind in ("too_few_matches", "too_few_inliers", "degenerate", "no_measurement")
            assert not p
            failures += 1
            continue
        assert p.shape == (2,) and p.dtype == np.float64
        localised += 1
        worst = max(worst, abs(p[0] - truth[0]), abs(p[1] - truth[1]))
    data = results["data"]
    assert localised == data["training_samples"]
    assert localised >= N - 4, (localised, failures)
    # The run's largest training error, state units (its frames are these frames).
    assert worst == pytest.approx(data["train_max_abs"], rel=1e-6, abs=1e-9)
    # Its own frames localise to within 10 cm of the true position.
    assert worst * m.metres_per_unit < 0.1


def test_vo_map_fails_typed_on_a_frame_it_cannot_place(vo_run):
    m = sightline.load_map(vo_run / "vo_map.json")
    blank = np.zeros((180, 240, 3), dtype=np.uint8)
    f = m.predict(blank)
    assert isinstance(f, sightline.Failure), f
    assert f.kind in ("too_few_matches", "too_few_inliers", "degenerate", "no_measurement")
    assert f.message


def test_vo_map_bad_frames_raise_bad_input(vo_run):
    m = sightline.load_map(vo_run)
    rgb = np.zeros((180, 240, 3), dtype=np.uint8)
    for bad, what in [
        (np.zeros((240, 180, 3), dtype=np.uint8), "shape"),
        (rgb.astype(np.float64), "dtype"),
        (np.zeros((180, 480, 3), dtype=np.uint8)[:, ::2], "C-contiguous"),
        ([[0, 0, 0]], "numpy.ndarray"),
    ]:
        with pytest.raises(sightline.BadInput) as e:
            m.predict(bad)
        assert e.value.field == "image" and what in str(e.value), (what, str(e.value))


def test_a_damaged_vo_map_file_is_bad_input(vo_run, tmp_path):
    doc = json.loads((vo_run / "vo_map.json").read_text())
    doc["database"]["frames"][0]["points"].pop()
    (tmp_path / "vo_map.json").write_text(json.dumps(doc))
    with pytest.raises(sightline.BadInput) as e:
        sightline.load_map(tmp_path)
    assert e.value.field == "path" and "points" in str(e.value)
