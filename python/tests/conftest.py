"""Shared helpers of the Python tests: the repository root and the `sightline` binary.

Tests that compare with the command line's JSON need the binary: `SIGHTLINE_BIN`, or
`target/release/sightline` / `target/debug/sightline` when built. Without one they are skipped,
unless `SIGHTLINE_REQUIRE_CLI=1` (as in `.ci/run`), where a missing binary fails them. Likewise
`SIGHTLINE_REQUIRE_CARLA=1` and `SIGHTLINE_REQUIRE_CONTROL=1` turn the skips of the optional
packages `carla` and `control` into failures.
"""

import json
import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _required(name):
    return os.environ.get(name) == "1"


def cli_binary():
    env = os.environ.get("SIGHTLINE_BIN")
    if env:
        return Path(env)
    for profile in ("release", "debug"):
        p = ROOT / "target" / profile / "sightline"
        if p.exists():
            return p
    return None


def require_binary():
    """The binary, or skip (fail with SIGHTLINE_REQUIRE_CLI=1) when there is none."""
    exe = cli_binary()
    if exe is None or not exe.exists():
        if _required("SIGHTLINE_REQUIRE_CLI"):
            pytest.fail("SIGHTLINE_REQUIRE_CLI=1 but no sightline binary (set SIGHTLINE_BIN)")
        pytest.skip("no sightline binary (build it or set SIGHTLINE_BIN) to compare with")
    return exe


@pytest.fixture(scope="session")
def cli():
    """Run the `sightline` binary: cli(*args) -> (exit code, parsed JSON stdout or text)."""
    exe = require_binary()

    def run(*args, cwd=None):
        p = subprocess.run(
            [str(exe), *map(str, args)], capture_output=True, text=True, cwd=cwd, check=False
        )
        try:
            out = json.loads(p.stdout)
        except json.JSONDecodeError:
            out = p.stdout
        return p.returncode, out, p.stderr

    return run


def optional(module, env):
    """Import an optional package, skipping (or failing when `env` = 1) when it is absent."""
    try:
        return __import__(module)
    except ImportError:
        if _required(env):
            pytest.fail(f"{env}=1 but {module} is not installed")
        pytest.skip(f"{module} is not installed")


def paper_waypoint():
    """The matrices of examples/paper-waypoint.toml, typed in again (not read through the code
    under test)."""
    import numpy as np

    a1 = np.array([[1.0, 0.1], [0.0, 1.0]])
    A = np.kron(np.eye(2), a1)
    B = np.kron(np.eye(2), np.array([[0.0], [1.0]]))
    C = np.kron(np.eye(2), np.array([[1.0, 0.0]]))
    H = -C.T.copy()
    return A, B, C, H
