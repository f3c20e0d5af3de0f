#!/usr/bin/env python3
"""Record a CARLA drive into a frame folder that Sightline reads (``[data] recorded = "DIR"``).

    python tools/carla/record.py --out DIR [--host 127.0.0.1] [--port 2000] [--frames 600]
        [--route ROUTE.csv] [--width 800] [--height 600] [--fov 90] [--fps 10]
        [--pattern %06d.png] [--spawn-z 0.5]

A camera with Sightline's dashboard mount (1.6 m forward of the vehicle origin, 1.7 m up,
level, looking forward, 90 degrees horizontal field of view) is attached to a vehicle, the world
runs in synchronous mode at ``--fps`` steps per second, and the vehicle is placed on the route one
step at a time (by default Sightline's reference loop: the circle of radius 40 m centred at
``(0, 40)``, through the origin heading east, counter-clockwise). Each step writes the camera's
frame under its CARLA frame number (``--pattern``, CARLA's own ``%06d.png`` by default; a
``.jpg`` pattern writes JPEG) and one row of ``poses.csv``: the camera's ``image.transform`` as
CARLA reports it. ``intrinsics.json`` records the size, the field of view, the mount and the
pattern. The folder is written as a temporary sibling and renamed into place at the end.

Frames of reference (the one conversion, here and in ``sightline_scene::recording``): CARLA
(Unreal) is **left-handed**, ``x`` forward, ``y`` right, ``z`` up, yaw in degrees clockwise seen
from above; Sightline is right-handed, ``x`` east, ``y`` north, ``z`` up, yaw counter-clockwise
from ``+x``. A point ``(x, y, z)`` in one is ``(x, -y, z)`` in the other, and a yaw ``psi`` is
``-psi``. The vehicle pose is the camera position moved back by the mount's forward offset along
the heading.

Needs a running CARLA server (0.9.x) for the drive itself; everything else here (the
conversions, the route, the folder writer) runs without one and is tested offline with real
``carla`` objects (``python/tests/test_carla.py``).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import re
import shutil
import sys
import tempfile
from dataclasses import dataclass
from typing import Iterable, List, Optional, Sequence, Tuple

#: Sightline's dashboard mount: metres forward of the vehicle origin and up.
MOUNT_FORWARD = 1.6
MOUNT_UP = 1.7
#: Sightline's reference loop: radius and centre (metres, Sightline's frame).
LOOP_RADIUS = 40.0
LOOP_CENTRE = (0.0, 40.0)
POSES_HEADER = ["frame", "x", "y", "z", "roll", "pitch", "yaw"]


@dataclass(frozen=True)
class Pose:
    """A vehicle pose in Sightline's frame: metres, and yaw in radians counter-clockwise."""

    x: float
    y: float
    yaw: float


# ---- the conversion (no server needed) -------------------------------------------------------


def camera_location(pose: Pose, forward: float = MOUNT_FORWARD, up: float = MOUNT_UP):
    """The camera centre ``(x, y, z)`` in Sightline's frame for a vehicle at ``pose``."""
    return (
        pose.x + forward * math.cos(pose.yaw),
        pose.y + forward * math.sin(pose.yaw),
        up,
    )


def vehicle_transform(carla, pose: Pose, z: float = 0.0):
    """The ``carla.Transform`` of a vehicle at ``pose`` (Sightline's frame) at height ``z``."""
    return carla.Transform(
        carla.Location(x=pose.x, y=-pose.y, z=z),
        carla.Rotation(pitch=0.0, yaw=-math.degrees(pose.yaw), roll=0.0),
    )


def camera_mount(carla, forward: float = MOUNT_FORWARD, up: float = MOUNT_UP):
    """The camera's transform relative to the vehicle (CARLA's attachment transform)."""
    return carla.Transform(carla.Location(x=forward, y=0.0, z=up), carla.Rotation())


def pose_from_camera_transform(transform, forward: float = MOUNT_FORWARD) -> Pose:
    """The vehicle pose (Sightline's frame) for a camera ``carla.Transform`` (as ``poses.csv``
    records it): the inverse of :func:`vehicle_transform` followed by :func:`camera_mount`."""
    yaw = -math.radians(transform.rotation.yaw)
    x = transform.location.x - forward * math.cos(yaw)
    y = -transform.location.y - forward * math.sin(yaw)
    return Pose(x, y, _wrap(yaw))


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


def pose_row(frame: int, transform) -> List[str]:
    """One row of ``poses.csv``: the camera transform exactly as CARLA reports it."""
    loc, rot = transform.location, transform.rotation
    return [str(int(frame))] + [
        repr(float(v)) for v in (loc.x, loc.y, loc.z, rot.roll, rot.pitch, rot.yaw)
    ]


# ---- routes ----------------------------------------------------------------------------------


def reference_loop(steps: int) -> List[Pose]:
    """``steps`` poses evenly spaced once around Sightline's reference loop, from the origin
    heading east, counter-clockwise."""
    if steps < 1:
        raise ValueError(f"--frames = {steps}: need at least one frame")
    cx, cy = LOOP_CENTRE
    out = []
    for k in range(steps):
        phase = 2.0 * math.pi * k / steps
        # Angle on the circle measured from the centre: the origin is at -pi/2.
        a = phase - math.pi / 2.0
        out.append(Pose(cx + LOOP_RADIUS * math.cos(a), cy + LOOP_RADIUS * math.sin(a), _wrap(phase)))
    return out


def read_route(path: str) -> List[Pose]:
    """A route CSV with the header ``x,y,yaw`` (metres, metres, degrees; Sightline's frame), as
    ``sightline render --trajectory`` reads."""
    with open(path, newline="") as f:
        rows = list(csv.reader(line for line in f if not line.lstrip().startswith("#")))
    if not rows:
        raise ValueError(f"{path}: empty route; the header must name x,y,yaw")
    head = [h.strip() for h in rows[0]]
    try:
        ix, iy, iyaw = head.index("x"), head.index("y"), head.index("yaw")
    except ValueError:
        raise ValueError(f"{path}: line 1: the header must name x, y and yaw") from None
    out = []
    for n, row in enumerate(rows[1:], start=2):
        if not row:
            continue
        try:
            x, y, yaw = float(row[ix]), float(row[iy]), float(row[iyaw])
        except (ValueError, IndexError):
            raise ValueError(f"{path}: line {n}: expected numbers x, y, yaw") from None
        if not all(math.isfinite(v) for v in (x, y, yaw)):
            raise ValueError(f"{path}: line {n}: non-finite value")
        out.append(Pose(x, y, math.radians(yaw)))
    if not out:
        raise ValueError(f"{path}: the route has no poses")
    return out


# ---- the folder ------------------------------------------------------------------------------


def check_pattern(pattern: str) -> str:
    """The pattern must hold one ``%d`` / ``%0Nd`` and end in ``.png``, ``.jpg`` or ``.jpeg``
    (the reader accepts the same; it tells PNG from JPEG by the file's contents)."""
    # The grammar of sightline_scene::recording::FramePattern: one %d or %0Nd, %% for a %.
    if not re.fullmatch(r"(?:[^%]|%%)*%(?:0\d+)?d(?:[^%]|%%)*", pattern) or "/" in pattern:
        raise ValueError(
            f"--pattern {pattern!r}: a file name with exactly one %d or %0Nd for the frame number "
            "(%06d.png)"
        )
    if not pattern.lower().endswith((".png", ".jpg", ".jpeg")):
        raise ValueError(f"--pattern {pattern!r}: frames are .png or .jpg")
    return pattern


class FolderWriter:
    """Writes a frame folder into a temporary sibling of ``out``; :meth:`finish` renames it into
    place (so ``out`` is complete or absent)."""

    def __init__(
        self,
        out: str,
        width: int,
        height: int,
        fov: float,
        pattern: str = "%06d.png",
        forward: float = MOUNT_FORWARD,
        up: float = MOUNT_UP,
        force: bool = False,
    ) -> None:
        if os.path.exists(out) and not force:
            raise FileExistsError(f"--out {out} exists; give --force to replace it")
        self.out = out
        self.pattern = check_pattern(pattern)
        parent = os.path.dirname(os.path.abspath(out))
        os.makedirs(parent, exist_ok=True)
        self.tmp = tempfile.mkdtemp(prefix=".record-", dir=parent)
        self.force = force
        self.intrinsics = {
            "width": int(width),
            "height": int(height),
            "fov": float(fov),
            "mount": {"forward": float(forward), "up": float(up)},
            "frame_pattern": pattern,
        }
        self.rows: List[List[str]] = []

    def frame_path(self, frame: int) -> str:
        return os.path.join(self.tmp, self.pattern % int(frame))

    def add(self, image) -> str:
        """Save a ``carla.Image`` (or anything with ``frame``, ``transform`` and
        ``save_to_disk(path)``) and record its pose; returns the file written."""
        path = self.frame_path(image.frame)
        image.save_to_disk(path)
        self.rows.append(pose_row(image.frame, image.transform))
        return path

    def finish(self) -> str:
        if not self.rows:
            self.abort()
            raise RuntimeError("no frame was recorded")
        with open(os.path.join(self.tmp, "intrinsics.json"), "w") as f:
            json.dump(self.intrinsics, f, indent=2)
            f.write("\n")
        with open(os.path.join(self.tmp, "poses.csv"), "w", newline="") as f:
            w = csv.writer(f, lineterminator="\n")
            w.writerow(POSES_HEADER)
            w.writerows(self.rows)
        if os.path.exists(self.out):
            shutil.rmtree(self.out)
        os.replace(self.tmp, self.out)
        return self.out

    def abort(self) -> None:
        shutil.rmtree(self.tmp, ignore_errors=True)


# ---- the drive (needs a server) --------------------------------------------------------------


def record(args: argparse.Namespace) -> str:  # pragma: no cover - needs a CARLA server
    import queue

    import carla

    route = read_route(args.route) if args.route else reference_loop(args.frames)
    client = carla.Client(args.host, args.port)
    client.set_timeout(args.timeout)
    world = client.get_world()
    original = world.get_settings()
    settings = world.get_settings()
    settings.synchronous_mode = True
    settings.fixed_delta_seconds = 1.0 / args.fps
    world.apply_settings(settings)
    writer = FolderWriter(
        args.out, args.width, args.height, args.fov, args.pattern, force=args.force
    )
    actors = []
    try:
        bp = world.get_blueprint_library()
        vehicle_bp = bp.filter(args.vehicle)[0]
        vehicle = world.spawn_actor(vehicle_bp, vehicle_transform(carla, route[0], args.spawn_z))
        actors.append(vehicle)
        vehicle.set_simulate_physics(False)
        cam_bp = bp.find("sensor.camera.rgb")
        cam_bp.set_attribute("image_size_x", str(args.width))
        cam_bp.set_attribute("image_size_y", str(args.height))
        cam_bp.set_attribute("fov", str(args.fov))
        camera = world.spawn_actor(cam_bp, camera_mount(carla), attach_to=vehicle)
        actors.append(camera)
        images: "queue.Queue" = queue.Queue()
        camera.listen(images.put)
        world.tick()
        images.get(timeout=args.timeout)  # the frame of the spawn tick
        for k, pose in enumerate(route):
            vehicle.set_transform(vehicle_transform(carla, pose, args.spawn_z))
            frame = world.tick()
            image = images.get(timeout=args.timeout)
            while image.frame < frame:
                image = images.get(timeout=args.timeout)
            writer.add(image)
            if (k + 1) % 50 == 0:
                print(f"{k + 1}/{len(route)} frames", file=sys.stderr)
        return writer.finish()
    except BaseException:
        writer.abort()
        raise
    finally:
        for a in reversed(actors):
            if hasattr(a, "stop"):
                a.stop()
            a.destroy()
        world.apply_settings(original)


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", required=True, help="the frame folder to write")
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=2000)
    p.add_argument("--timeout", type=float, default=10.0, help="seconds per server call")
    p.add_argument("--frames", type=int, default=600, help="frames once around the loop")
    p.add_argument("--route", help="CSV x,y,yaw (m, m, degrees; Sightline's frame) instead")
    p.add_argument("--width", type=int, default=800)
    p.add_argument("--height", type=int, default=600)
    p.add_argument("--fov", type=float, default=90.0, help="horizontal field of view, degrees")
    p.add_argument("--fps", type=float, default=10.0, help="synchronous steps per second")
    p.add_argument("--pattern", default="%06d.png", help="frame file names (%%06d.png, %%06d.jpg)")
    p.add_argument("--vehicle", default="vehicle.tesla.model3", help="blueprint filter")
    p.add_argument("--spawn-z", type=float, default=0.5, help="vehicle origin height (m)")
    p.add_argument("--force", action="store_true", help="replace an existing --out")
    return p


def main(argv: Optional[Sequence[str]] = None) -> int:  # pragma: no cover - needs a server
    args = parser().parse_args(argv)
    try:
        check_pattern(args.pattern)
        out = record(args)
    except (ValueError, FileExistsError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"recorded {out}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
