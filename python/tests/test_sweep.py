"""sweep: shards spread over a process pool (and a Dask LocalCluster when dask is installed),
merged as `sweep merge` does, give the cells.csv of one unsharded run byte for byte."""

import concurrent.futures
import importlib.util
import multiprocessing

import pytest

import sightline
from conftest import ROOT

SMALL = ROOT / "examples/cluster/small.toml"


@pytest.fixture(scope="module")
def unsharded(tmp_path_factory):
    out = tmp_path_factory.mktemp("one") / "sweep"
    r = sightline.sweep(SMALL, out)
    assert r["cells"] == 4
    return (out / "cells.csv").read_bytes()


def test_process_pool_equals_one_run(tmp_path, unsharded):
    spawn = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(max_workers=2, mp_context=spawn) as pool:
        r = sightline.sweep(SMALL, tmp_path / "pool", executor=pool, shards=3)
    assert r == {"cells": 4, "shards": 3, "out": tmp_path / "pool"}
    got = (tmp_path / "pool" / "cells.csv").read_bytes()
    assert got == unsharded
    assert (tmp_path / "pool" / "manifest.json").exists()
    # The shard directories were temporary.
    assert [p.name for p in tmp_path.iterdir()] == ["pool"]


@pytest.mark.skipif(importlib.util.find_spec("distributed") is None, reason="dask.distributed not installed")
def test_dask_local_cluster_equals_one_run(tmp_path, unsharded):
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as lc:
        with Client(lc) as client:
            r = sightline.sweep(SMALL, tmp_path / "dask", executor=client)
    assert r["cells"] == 4 and r["shards"] == 4
    assert (tmp_path / "dask" / "cells.csv").read_bytes() == unsharded


def test_bad_sweeps_raise_bad_input(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(f'base = "{ROOT / "examples/cluster/small-base.toml"}"\n[[axes]]\nname = "camera.sigma"\nvalues = []\n')
    with pytest.raises(sightline.BadInput) as e:
        sightline.sweep(bad, tmp_path / "o")
    assert "axes.values" in str(e.value)
    with pytest.raises(sightline.BadInput):
        sightline.sweep(SMALL, tmp_path / "o", executor=object())
    fork = multiprocessing.get_context("fork")
    with concurrent.futures.ProcessPoolExecutor(max_workers=1, mp_context=fork) as pool:
        with pytest.raises(sightline.BadInput) as e:
            sightline.sweep(SMALL, tmp_path / "o", executor=pool)
    assert e.value.field is None or e.value.field == "executor"
    assert "spawn" in str(e.value)
    assert not (tmp_path / "o").exists()
