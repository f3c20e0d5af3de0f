"""render: the same pixels as `sightline render --trajectory` (read back through
open_recording, the recorded-frame reader)."""

import numpy as np
import pytest

import sightline


def test_render_equals_the_cli_frames(cli, tmp_path):
    poses = tmp_path / "poses.csv"
    poses.write_text("x,y,yaw\n0,0,0\n12.5,3,30\n")
    code, _, err = cli("render", "--trajectory", poses, "--width", 64, "--height", 48, "--out", tmp_path / "f")
    assert code == 0, err
    rec = sightline.open_recording(tmp_path / "f")
    assert len(rec) == 2 and rec.frame_pattern == "frame_%05d.png"
    for i, (x, y, yaw) in enumerate([(0, 0, 0), (12.5, 3, 30)]):
        rgb, depth = sightline.render(x, y, yaw, width=64, height=48)
        assert rgb.shape == (48, 64, 3) and rgb.dtype == np.uint8
        assert depth.shape == (48, 64) and depth.dtype == np.float32
        assert np.array_equal(rgb, rec.frame(i))
        assert rec.poses[i][1] == pytest.approx(x, abs=1e-9)


def test_render_bad_input():
    with pytest.raises(sightline.BadInput) as e:
        sightline.render(float("nan"), 0, 0)
    assert e.value.field == "x"
    with pytest.raises(sightline.BadInput):
        sightline.render(0, 0, 0, width=0)
