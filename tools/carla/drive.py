#!/usr/bin/env python3
"""Drive a CARLA vehicle in closed loop: CARLA renders the dashboard camera, a Sightline
perception map reads each frame, and a controller served by ``sightline serve`` closes the loop.

    sightline serve controller.json --listen 127.0.0.1:7878 &
    python tools/carla/drive.py --map RUN/cnn_map.json --controller 127.0.0.1:7878 \\
        [--host 127.0.0.1] [--port 2000] [--steps 400] [--out drive.csv]

The loop is the paper's (Section 5): the plant is the double integrator in state units,
``x = [p1, v1, p2, v2]``, ``dt = 0.1``, simulated here; the vehicle is placed at the plant's
pose each step (``40 m`` per state unit, heading ``atan2(v2, v1)``, held below a speed of
``1e-3``: Sightline's ``PlantToPose``), CARLA renders the camera with Sightline's dashboard
mount in synchronous mode, and the map's position estimate ``y`` goes to the controller in
tracking-error form (``y - r_k`` for the reference ``r_k``: the circle of radius 1 around
``(0, 1)`` with ``--period`` steps); the reply ``u`` is the plant's input. ``--out`` writes one
row per step: ``k, p1, p2, r1, r2, y1, y2, u1, u2`` (``y`` empty when the map refused the
frame; the controller then gets the last good measurement).

The map's frames are what it was trained on: the camera is set to the map's working resolution
and frames are converted to greyscale as ``sightline_scene::Frame::grey`` does
(``(299 R + 587 G + 114 B + 500) / 1000``); a pixel map (``perception_map.json``) takes the
greyscale frame flattened.

Needs a CARLA server (and ``sightline serve``) to run; the plant, the reference, the pose
mapping, the frame conversion and the controller client run without CARLA and are tested
offline (``python/tests/test_carla.py``).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import socket
import sys
from typing import List, Optional, Sequence, Tuple

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import record  # noqa: E402  (the same conversions as the recorder)

DT = 0.1
METRES_PER_UNIT = 40.0
MIN_SPEED = 1e-3


# ---- the plant and the reference (no server needed) ------------------------------------------


def plant_matrices(dt: float = DT):
    """The waypoint plant's ``A``, ``B`` (state ``[p1, v1, p2, v2]``, input accelerations)."""
    a1 = np.array([[1.0, dt], [0.0, 1.0]])
    b1 = np.array([[0.0], [1.0]])
    return np.kron(np.eye(2), a1), np.kron(np.eye(2), b1)


def reference(period: int, steps: int) -> np.ndarray:
    """Waypoints ``r_k`` (``steps + 1`` rows, positions in state units): the circle of radius 1
    centred at ``(0, 1)`` from the origin, counter-clockwise, ``period`` steps a lap."""
    k = np.arange(steps + 1)
    a = 2.0 * np.pi * k / period - np.pi / 2.0
    return np.column_stack([np.cos(a), 1.0 + np.sin(a)])


def pose_of_state(x: np.ndarray, last_yaw: float, metres_per_unit: float = METRES_PER_UNIT):
    """The vehicle pose of a plant state (Sightline's ``PlantToPose``): metres, radians."""
    p1, v1, p2, v2 = (float(v) for v in x)
    yaw = math.atan2(v2, v1) if math.hypot(v1, v2) >= MIN_SPEED else last_yaw
    return record.Pose(metres_per_unit * p1, metres_per_unit * p2, yaw)


def grey(rgb: np.ndarray) -> np.ndarray:
    """Greyscale as Sightline's renderer computes it: ``(299 R + 587 G + 114 B + 500) // 1000``."""
    rgb = np.asarray(rgb, dtype=np.uint32)
    return ((299 * rgb[..., 0] + 587 * rgb[..., 1] + 114 * rgb[..., 2] + 500) // 1000).astype(
        np.uint8
    )


def carla_rgb(raw: bytes, width: int, height: int) -> np.ndarray:
    """A ``carla.Image``'s ``raw_data`` (BGRA, 8 bits each, row-major) as ``(H, W, 3)`` RGB."""
    a = np.frombuffer(raw, dtype=np.uint8)
    if a.size != 4 * width * height:
        raise ValueError(f"raw image has {a.size} bytes; {width} x {height} BGRA needs {4 * width * height}")
    return a.reshape(height, width, 4)[..., [2, 1, 0]]


def map_input(map_, rgb: np.ndarray) -> np.ndarray:
    """The frame as the map takes it: the RGB frame itself for the visual-odometry map,
    otherwise greyscale, as float64 pixel values 0-255."""
    shape = map_.image_shape
    if getattr(map_, "kind", None) == "vo":
        if shape is not None and rgb.shape[:2] != tuple(shape):
            raise ValueError(f"frame is {rgb.shape[1]} x {rgb.shape[0]}; the map works at {shape[1]} x {shape[0]}")
        return np.ascontiguousarray(rgb, dtype=np.uint8)
    g = grey(rgb).astype(np.float64)
    if shape is not None and g.shape != tuple(shape):
        raise ValueError(f"frame is {g.shape[1]} x {g.shape[0]}; the map works at {shape[1]} x {shape[0]}")
    return np.ascontiguousarray(g)


# ---- the controller client (needs `sightline serve`, not CARLA) -------------------------------


class ServeClient:
    """A lock-step client of ``sightline serve``'s line-delimited JSON protocol."""

    def __init__(self, host: str, port: int, timeout: float = 10.0) -> None:
        self.sock = socket.create_connection((host, port), timeout=timeout)
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.file = self.sock.makefile("rwb")

    def _call(self, msg: dict) -> dict:
        self.file.write(json.dumps(msg).encode() + b"\n")
        self.file.flush()
        line = self.file.readline()
        if not line:
            raise ConnectionError("the controller server closed the connection")
        reply = json.loads(line)
        if "error" in reply:
            raise ValueError(f"controller server: {reply['error']}")
        return reply

    def step(self, y: Sequence[float]) -> np.ndarray:
        """``u_k`` for ``y_k``."""
        return np.asarray(self._call({"y": [float(v) for v in y]})["u"], dtype=np.float64)

    def reset(self) -> None:
        self._call({"reset": True})

    def close(self) -> None:
        self.file.close()
        self.sock.close()


class Loop:
    """The plant, the reference and the bookkeeping of one closed-loop run (no CARLA in here:
    :meth:`step` takes the map's measurement and returns the next pose to render)."""

    def __init__(self, client, period: int, steps: int, dt: float = DT) -> None:
        self.A, self.B = plant_matrices(dt)
        self.client = client
        self.r = reference(period, steps)
        self.x = np.array([self.r[0, 0], 0.0, self.r[0, 1], 0.0])
        self.k = 0
        self.yaw = 0.0
        self.last_y: Optional[np.ndarray] = None
        self.rows: List[List[float]] = []

    def pose(self):
        p = pose_of_state(self.x, self.yaw)
        self.yaw = p.yaw
        return p

    def step(self, y: Optional[np.ndarray]):
        """One step: ``y`` is the map's position estimate (``None``: the map refused the frame)."""
        r = self.r[self.k]
        seen = y if y is not None else self.last_y
        if seen is None:
            seen = r.copy()
        self.last_y = seen
        u = self.client.step(seen - r)
        self.rows.append(
            [self.k, self.x[0], self.x[2], r[0], r[1]]
            + (list(y) if y is not None else [float("nan")] * 2)
            + list(u)
        )
        self.x = self.A @ self.x + self.B @ u
        self.k += 1
        return self.pose()

    def write(self, path: str) -> None:
        with open(path, "w", newline="") as f:
            w = csv.writer(f, lineterminator="\n")
            w.writerow(["k", "p1", "p2", "r1", "r2", "y1", "y2", "u1", "u2"])
            for row in self.rows:
                w.writerow(["" if isinstance(v, float) and math.isnan(v) else repr(float(v)) if i else int(v)
                            for i, v in enumerate(row)])


# ---- the drive (needs a server) ---------------------------------------------------------------


def drive(args: argparse.Namespace) -> Loop:  # pragma: no cover - needs a CARLA server
    import queue

    import carla

    import sightline

    m = sightline.load_map(args.map)
    if m.image_shape is None:
        raise ValueError("--map: give a map of images with a known shape (cnn_map.json, vo_map.json)")
    height, width = m.image_shape
    host, port = args.controller.rsplit(":", 1)
    client = ServeClient(host, int(port))
    loop = Loop(client, args.period, args.steps)
    carla_client = carla.Client(args.host, args.port)
    carla_client.set_timeout(args.timeout)
    world = carla_client.get_world()
    original = world.get_settings()
    settings = world.get_settings()
    settings.synchronous_mode = True
    settings.fixed_delta_seconds = DT
    world.apply_settings(settings)
    actors = []
    try:
        bp = world.get_blueprint_library()
        vehicle = world.spawn_actor(
            bp.filter(args.vehicle)[0], record.vehicle_transform(carla, loop.pose(), args.spawn_z)
        )
        actors.append(vehicle)
        vehicle.set_simulate_physics(False)
        cam_bp = bp.find("sensor.camera.rgb")
        cam_bp.set_attribute("image_size_x", str(width))
        cam_bp.set_attribute("image_size_y", str(height))
        cam_bp.set_attribute("fov", "90")
        camera = world.spawn_actor(cam_bp, record.camera_mount(carla), attach_to=vehicle)
        actors.append(camera)
        images: "queue.Queue" = queue.Queue()
        camera.listen(images.put)
        pose = loop.pose()
        for _ in range(args.steps):
            vehicle.set_transform(record.vehicle_transform(carla, pose, args.spawn_z))
            frame = world.tick()
            image = images.get(timeout=args.timeout)
            while image.frame < frame:
                image = images.get(timeout=args.timeout)
            rgb = carla_rgb(bytes(image.raw_data), image.width, image.height)
            try:
                p = m.predict(map_input(m, rgb))
                y = None if isinstance(p, sightline.Failure) else p[:2]
            except sightline.BadInput:
                y = None
            pose = loop.step(y)
        return loop
    finally:
        for a in reversed(actors):
            if hasattr(a, "stop"):
                a.stop()
            a.destroy()
        world.apply_settings(original)
        client.close()


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--map", required=True, help="cnn_map.json or vo_map.json of a run directory (or the directory)")
    p.add_argument("--controller", default="127.0.0.1:7878", help="sightline serve's HOST:PORT")
    p.add_argument("--host", default="127.0.0.1", help="the CARLA server")
    p.add_argument("--port", type=int, default=2000)
    p.add_argument("--timeout", type=float, default=10.0)
    p.add_argument("--steps", type=int, default=400)
    p.add_argument("--period", type=int, default=200, help="steps per lap of the reference")
    p.add_argument("--vehicle", default="vehicle.tesla.model3")
    p.add_argument("--spawn-z", type=float, default=0.5)
    p.add_argument("--out", help="CSV of the run (k, p1, p2, r1, r2, y1, y2, u1, u2)")
    return p


def main(argv: Optional[Sequence[str]] = None) -> int:  # pragma: no cover - needs a server
    args = parser().parse_args(argv)
    loop = drive(args)
    if args.out:
        loop.write(args.out)
    err = max(math.hypot(r[1] - r[3], r[2] - r[4]) for r in loop.rows)
    print(f"{len(loop.rows)} steps; largest tracking error {err:.4f} state units")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
