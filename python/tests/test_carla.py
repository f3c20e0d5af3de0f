"""tools/carla: the frame conversion and the folder layout of record.py tested offline with real
`carla` objects (the client's Transform works without a server), the folder read back by the
same reader as `[data] recorded`; drive.py's plant, pose mapping, frame conversion and
controller client against a real `sightline serve` on loopback."""

import importlib.util
import math
import re
import struct
import subprocess
import sys
import zlib

import numpy as np
import pytest

import sightline
from conftest import ROOT, optional, paper_waypoint, require_binary


def _load(name):
    path = ROOT / "tools" / "carla" / f"{name}.py"
    sys.path.insert(0, str(path.parent))
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


record = _load("record")
drive = _load("drive")

POSES = [
    record.Pose(0.0, 0.0, 0.0),
    record.Pose(12.5, -3.25, 0.7),
    record.Pose(-8.0, 41.0, -2.5),
    record.Pose(3.0, 79.5, math.pi - 1e-3),
]


@pytest.fixture(scope="module")
def carla():
    return optional("carla", "SIGHTLINE_REQUIRE_CARLA")


def _camera_transform(carla, pose):
    """The camera's world transform, composed by CARLA's own matrices (vehicle, then mount)."""
    m = np.array(record.vehicle_transform(carla, pose).get_matrix()) @ np.array(
        record.camera_mount(carla).get_matrix()
    )
    yaw = math.degrees(math.atan2(m[1, 0], m[0, 0]))
    return carla.Transform(carla.Location(x=m[0, 3], y=m[1, 3], z=m[2, 3]), carla.Rotation(yaw=yaw)), m


def test_carla_is_left_handed_as_documented(carla):
    f = carla.Rotation(yaw=90.0).get_forward_vector()
    # Yaw 90 faces CARLA's +y, which the conversion maps to Sightline's -y (south).
    assert abs(f.x) < 1e-6 and abs(f.y - 1.0) < 1e-6
    t = record.vehicle_transform(carla, record.Pose(0.0, 0.0, math.pi / 2))  # facing north
    f = t.get_forward_vector()
    assert abs(f.x) < 1e-6 and abs(f.y + 1.0) < 1e-6


def test_camera_transform_round_trip_through_carla_matrices(carla):
    for p in POSES:
        t, m = _camera_transform(carla, p)
        cx, cy, cz = record.camera_location(p)
        # CARLA's composed camera position is ours with y mirrored.
        assert m[0, 3] == pytest.approx(cx, abs=1e-4)
        assert m[1, 3] == pytest.approx(-cy, abs=1e-4)
        assert m[2, 3] == pytest.approx(cz, abs=1e-4)
        # Its forward axis (first column) is our heading with y mirrored.
        assert m[0, 0] == pytest.approx(math.cos(p.yaw), abs=1e-5)
        assert m[1, 0] == pytest.approx(-math.sin(p.yaw), abs=1e-5)
        back = record.pose_from_camera_transform(t)
        assert back.x == pytest.approx(p.x, abs=1e-4) and back.y == pytest.approx(p.y, abs=1e-4)
        assert math.cos(back.yaw - p.yaw) == pytest.approx(1.0, abs=1e-9)


def _png(rgb):
    """A PNG of an (H, W, 3) uint8 array (stored scanlines, filter 0): test data only."""
    h, w, _ = rgb.shape
    raw = b"".join(b"\x00" + rgb[i].tobytes() for i in range(h))

    def chunk(kind, data):
        c = kind + data
        return struct.pack(">I", len(data)) + c + struct.pack(">I", zlib.crc32(c) & 0xFFFFFFFF)

    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
        + chunk(b"IDAT", zlib.compress(raw))
        + chunk(b"IEND", b"")
    )


class _Image:
    """What record.FolderWriter uses of a carla.Image: frame, transform, save_to_disk."""

    def __init__(self, frame, transform, rgb):
        self.frame, self.transform, self._rgb = frame, transform, rgb

    def save_to_disk(self, path):
        with open(path, "wb") as f:
            f.write(_png(self._rgb))


def test_recorded_folder_reads_back_with_the_poses(carla, tmp_path):
    w, h = 32, 24
    out = tmp_path / "rec"
    writer = record.FolderWriter(str(out), w, h, 90.0, "%06d.png")
    rng = np.random.default_rng(3)
    pixels = {}
    for k, p in enumerate(POSES):
        t, _ = _camera_transform(carla, p)
        rgb = rng.integers(0, 256, size=(h, w, 3), dtype=np.uint8)
        frame = 5000 + 7 * k  # CARLA's frame counter, not 0..N-1
        pixels[frame] = rgb
        writer.add(_Image(frame, t, rgb))
    assert not out.exists()  # written aside until finished
    writer.finish()
    names = sorted(p.name for p in out.iterdir())
    assert names == ["005000.png", "005007.png", "005014.png", "005021.png", "intrinsics.json", "poses.csv"]
    assert (out / "poses.csv").read_text().splitlines()[0] == "frame,x,y,z,roll,pitch,yaw"
    rec = sightline.open_recording(out)
    assert rec.frame_pattern == "%06d.png"
    assert rec.camera["fx"] == pytest.approx(w / 2) and rec.camera["cx"] == pytest.approx(w / 2)
    for k, p in enumerate(POSES):
        frame, x, y, yaw = rec.poses[k]
        assert frame == 5000 + 7 * k
        assert x == pytest.approx(p.x, abs=1e-4) and y == pytest.approx(p.y, abs=1e-4)
        assert math.cos(yaw - p.yaw) == pytest.approx(1.0, abs=1e-9)
        assert np.array_equal(rec.frame(k), pixels[frame])


def test_recorder_refuses_bad_patterns_and_existing_output(tmp_path):
    for bad in ["frame.png", "%s.png", "%06d.bmp", "a/%06d.png"]:
        with pytest.raises(ValueError):
            record.check_pattern(bad)
    (tmp_path / "x").mkdir()
    with pytest.raises(FileExistsError):
        record.FolderWriter(str(tmp_path / "x"), 8, 8, 90.0)
    w = record.FolderWriter(str(tmp_path / "y"), 8, 8, 90.0)
    with pytest.raises(RuntimeError):
        w.finish()  # nothing recorded: nothing left behind
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x"]


def test_reference_loop_and_routes(tmp_path):
    loop = record.reference_loop(200)
    assert (loop[0].x, loop[0].y, loop[0].yaw) == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)
    for p in loop:
        assert math.hypot(p.x - 0.0, p.y - 40.0) == pytest.approx(40.0, abs=1e-9)
    # Counter-clockwise: the heading is the tangent, increasing with the phase.
    q = loop[50]
    assert q.x == pytest.approx(40.0) and q.y == pytest.approx(40.0)
    assert q.yaw == pytest.approx(math.pi / 2)
    route = tmp_path / "route.csv"
    route.write_text("# comment\nx,y,yaw\n1,2,90\n3,4,-45\n")
    r = record.read_route(str(route))
    assert r[0] == record.Pose(1.0, 2.0, math.pi / 2) and r[1].yaw == pytest.approx(-math.pi / 4)
    route.write_text("x,y\n1,2\n")
    with pytest.raises(ValueError, match="line 1"):
        record.read_route(str(route))


def test_drive_plant_pose_and_frames():
    A, B = drive.plant_matrices()
    A0, B0, C0, H0 = paper_waypoint()
    assert np.array_equal(A, A0) and np.array_equal(B, B0)
    r = drive.reference(200, 10)
    assert np.allclose(r[0], [0.0, 0.0]) and np.allclose(np.hypot(r[:, 0], r[:, 1] - 1.0), 1.0)
    p = drive.pose_of_state(np.array([0.5, 0.3, 0.25, -0.3]), 0.0)
    assert (p.x, p.y) == (20.0, 10.0) and p.yaw == pytest.approx(-math.pi / 4)
    held = drive.pose_of_state(np.array([0.0, 1e-5, 0.0, 0.0]), 1.25)
    assert held.yaw == 1.25
    bgra = bytes([10, 20, 30, 255, 0, 0, 255, 255])  # two pixels, BGRA
    rgb = drive.carla_rgb(bgra, 2, 1)
    assert rgb.tolist() == [[[30, 20, 10], [255, 0, 0]]]
    g = drive.grey(rgb)
    # (299*30 + 587*20 + 114*10 + 500) // 1000 = 22; (299*255 + 500) // 1000 = 76.
    assert g.tolist() == [[22, 76]]
    with pytest.raises(ValueError):
        drive.carla_rgb(bgra, 3, 1)


def test_drive_loop_against_sightline_serve(tmp_path):
    exe = require_binary()
    A, B, C, H = paper_waypoint()
    k = sightline.synthesize(A, B, C, H, horizon=30)
    path = k.save(tmp_path / "k.json")
    proc = subprocess.Popen(
        [str(exe), "serve", str(path), "--listen", "127.0.0.1:0"],
        stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True,
    )
    try:
        port = None
        for _ in range(50):
            line = proc.stderr.readline()
            m = re.search(r"127\.0\.0\.1:(\d+)", line)
            if m:
                port = int(m.group(1))
                break
        assert port, "serve printed no address"
        client = drive.ServeClient("127.0.0.1", port)
        loop = drive.Loop(client, period=200, steps=60)
        # The controller stepped here from its realisation, independently of the server.
        ak, bk, ck, dk = k.realisation()
        xi = np.zeros(ak.shape[0])
        x = loop.x.copy()
        for step in range(60):
            y = loop.x[[0, 2]] + 0.001 * np.sin(step)  # a perception error of 1e-3
            ref = loop.r[step]
            e = y - ref
            u_here = ck @ xi + dk @ e
            xi = ak @ xi + bk @ e
            loop.step(y)
            assert np.allclose(loop.rows[-1][-2:], u_here, atol=1e-9)
            x = A @ x + B @ u_here
            assert np.allclose(loop.x, x, atol=1e-9)
        # The loop tracks the circle: from rest, the error peaks in the first steps and stays
        # bounded (the reference moves 0.031 a step).
        errs = [math.hypot(r_[1] - r_[3], r_[2] - r_[4]) for r_ in loop.rows]
        assert max(errs) < 0.2 and errs[-1] < max(errs)
        out = tmp_path / "drive.csv"
        loop.write(str(out))
        assert out.read_text().splitlines()[0] == "k,p1,p2,r1,r2,y1,y2,u1,u2"
        client.close()
    finally:
        proc.terminate()
        proc.wait(timeout=10)
