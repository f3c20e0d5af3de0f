#!/usr/bin/env python3
"""Close the paper's perception loop from Python against `sightline serve`, the way a simulator
client (CARLA, a robot stack) would: plain TCP socket, one JSON object per line.

    sightline synth --preset paper-waypoint-robust --save robust.json
    sightline serve robust.json --listen 127.0.0.1:7878 &
    python3 examples/python/serve_client.py --port 7878

Everything but the controller is simulated here in numpy (needs only numpy):
  * the synthetic camera of Section 5: a 64 x 64 image of a blurry white circle (Gaussian blob,
    sigma 0.2) at the position, field of view [-2, 2]^2, row 0 at the top;
  * a linear pixel map p(z) = W z + b fitted by ridge regression on images rendered around the
    reference circle (the perception system whose errors the controller must tolerate);
  * the 2D double integrator (dt = 0.1) tracking a circle of radius 1: the controller is fed
    y - r (waypoint tracking-error form, as `sightline presets paper-waypoint` documents).

A two-degree-of-freedom controller file (a feedforward plan beside the feedback) subtracts the
plan's q(k) and adds u_ff(k) in the server: send the raw measurement y instead of y - r and start
the plant at the plan's start state (ff_x0 in the .npz, feedforward.x_start in the JSON file).
"""
import argparse
import json
import socket
import time

import numpy as np

W, H, SIGMA, FOV = 64, 64, 0.2, (-2.0, 2.0)
U = FOV[0] + (np.arange(W) + 0.5) * (FOV[1] - FOV[0]) / W          # column centres (world x)
V = FOV[1] - (np.arange(H) + 0.5) * (FOV[1] - FOV[0]) / H          # row centres (world y, top first)


def render(pos):
    gx = np.exp(-((U - pos[0]) ** 2) / (2 * SIGMA**2))
    gy = np.exp(-((V - pos[1]) ** 2) / (2 * SIGMA**2))
    return np.outer(gy, gx).ravel()


def circle(k, period, radius=1.0):
    a = 2 * np.pi * k / period
    return np.array([radius * np.cos(a), radius * np.sin(a)])


def fit_map(rng, period, count=3000, spread=0.25, lam=1e-6):
    pos = np.array([circle(rng.integers(period), period) for _ in range(count)])
    pos += rng.uniform(-spread, spread, pos.shape)
    z = np.array([render(p) for p in pos])
    zc, pc = z - z.mean(0), pos - pos.mean(0)
    # Ridge in the dual (count x count) form: W = pc' (Z Z' + lam I)^-1 Z.
    alpha = np.linalg.solve(zc @ zc.T + lam * np.eye(count), pc)
    weights = alpha.T @ zc
    bias = pos.mean(0) - weights @ z.mean(0)
    return weights, bias


class Controller:
    """A connection to `sightline serve`."""

    def __init__(self, host, port):
        self.sock = socket.create_connection((host, port))
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.reader = self.sock.makefile("rb")

    def ask(self, obj):
        self.sock.sendall((json.dumps(obj) + "\n").encode())
        reply = json.loads(self.reader.readline())
        if "error" in reply:
            raise RuntimeError(f"server: {reply['error']}")
        return reply

    def step(self, y):
        return self.ask({"y": [float(v) for v in y]})


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--host", default="127.0.0.1")
    ap.add_argument("--port", type=int, required=True)
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--period", type=int, default=200, help="steps per lap of the circle")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    weights, bias = fit_map(rng, args.period)
    ctrl = Controller(args.host, args.port)
    ctrl.ask({"reset": True})
    dt = 0.1
    r = circle(0, args.period)
    x = np.array([r[0] + 0.05, 0.0, r[1] - 0.05, 0.0])      # [p1, v1, p2, v2], at rest near r_0
    worst_track = worst_err = 0.0
    start = time.perf_counter()
    for k in range(args.steps):
        pos = x[[0, 2]]
        y = weights @ render(pos) + bias                      # the perception map, in numpy
        worst_err = max(worst_err, np.abs(y - pos).max())
        worst_track = max(worst_track, np.abs(pos - r).max())
        reply = ctrl.step(y - r)                              # tracking-error form
        assert reply["k"] == k, f"expected step {k}, got {reply['k']}"
        u = np.array(reply["u"])
        x = np.array([x[0] + dt * x[1], x[1] + u[0], x[2] + dt * x[3], x[3] + u[1]])
        r = circle(k + 1, args.period)
        if k == args.steps // 2:
            checkpoint = ctrl.ask({"state": True})["state"]
    seconds = time.perf_counter() - start
    # A checkpoint restores exactly: replaying from it gives the same input.
    ctrl.ask({"restore": checkpoint})
    print(f"{args.steps} steps in {seconds:.2f} s ({args.steps / seconds:.0f} steps/s incl. rendering and the map)")
    print(f"worst tracking error ||p - r||_inf = {worst_track:.4f}; worst perception error ||p(z) - p||_inf = {worst_err:.4f}")
    print(f"checkpoint at step {checkpoint['k']} restored (controller state of length {len(checkpoint['xi'])})")


if __name__ == "__main__":
    main()
