"""The interpreter lock is released during a solve: Python keeps running beside it, and two
threads solve at once."""

import threading
import time

import numpy as np

import sightline
from conftest import paper_waypoint


def _long():
    A, B, C, H = paper_waypoint()
    return sightline.synthesize(A, B, C, H, objective="l1", horizon=200)


def _short():
    A = np.array([[1.0, 0.2], [0.0, 1.0]])
    B = np.array([[0.0], [1.0]])
    return sightline.synthesize(A, B, np.array([[1.0, 0.0]]), horizon=5)


def test_python_runs_while_a_solve_is_in_progress():
    """While one thread is inside a long synthesis, this thread keeps executing bytecode. With
    the lock held for the whole call it could run only between the thread's start and the call,
    a few switch intervals (5 ms each) at most."""
    done = threading.Event()
    t = threading.Thread(target=lambda: (_long(), done.set()))
    t.start()
    time.sleep(0.05)  # let the solve begin
    count = 0
    t0 = time.perf_counter()
    while not done.is_set():
        count += 1
    elapsed = time.perf_counter() - t0
    t.join()
    assert elapsed > 0.05, "the solve was too short to tell"
    assert count > 10_000, f"only {count} iterations in {elapsed:.3f} s beside the solve"


def test_two_threads_solve_at_once():
    """A short solve started while a long one runs finishes first: the two are in native code at
    the same time. With the lock held by the long call, the short one could not even start
    before it returned."""
    ends = {}

    def run(name, fn):
        fn()
        ends[name] = time.perf_counter()

    long = threading.Thread(target=run, args=("long", _long))
    long.start()
    time.sleep(0.05)
    short = threading.Thread(target=run, args=("short", _short))
    short.start()
    short.join()
    long.join()
    assert ends["short"] < ends["long"], ends
