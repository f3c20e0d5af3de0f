"""design: the same outcome as `sightline design` on the shipped example, from paths and from
arrays; the controller it returns certifies, audits and reduces through the same code paths as
the command line."""

import json

import numpy as np
import pytest

import sightline
from conftest import ROOT

EX = ROOT / "examples" / "design"


@pytest.fixture(scope="module")
def designed(tmp_path_factory):
    out = tmp_path_factory.mktemp("design") / "py"
    d = sightline.design(
        EX / "SYSTEM.toml", EX / "TRAIN.npz", samples=EX / "SAMPLES.npz",
        reference=EX / "REF.csv", out=out,
    )
    return d


def test_design_equals_the_cli(cli, designed, tmp_path):
    code, _, err = cli(
        "design", "--system", EX / "SYSTEM.toml", "--data", EX / "TRAIN.npz",
        "--samples", EX / "SAMPLES.npz", "--reference", EX / "REF.csv", "--out", tmp_path / "cli",
    )
    assert code == 0, err
    theirs = json.loads((tmp_path / "cli" / "summary.json").read_text())
    mine = designed.summary
    assert designed.certified and designed.verdict == "ok"
    for key in ("model", "delta_ref", "r_ref"):
        assert mine[key] == theirs[key], key
    assert mine["gamma"] == pytest.approx(theirs["gamma"], rel=1e-12)
    assert mine["objective"] == pytest.approx(theirs["objective"], rel=1e-12)
    a = sightline.load(tmp_path / "cli" / "controller.json")
    assert np.array_equal(a.phi_xe, designed.controller.phi_xe)


def test_design_from_arrays_equals_design_from_files(designed, tmp_path):
    train = np.load(EX / "TRAIN.npz")
    samples = np.load(EX / "SAMPLES.npz")
    ref = np.loadtxt(EX / "REF.csv", delimiter=",", comments="#", skiprows=1)
    d = sightline.design(
        EX / "SYSTEM.toml",
        {"states": train["states"], "measurements": train["measurements"]},
        samples={k: samples[k] for k in ("centers", "states", "measurements")},
        reference=ref,
        out=tmp_path / "arrays",
    )
    assert d.summary["model"] == designed.summary["model"]
    assert d.summary["gamma"] == designed.summary["gamma"]


def test_certify_audit_reduce(cli, designed, tmp_path):
    k = designed.controller
    cert = k.certify()
    assert cert["certified"] and cert["spec_source"] == "stored_in_file"
    code, theirs, err = cli("certify", designed.out / "controller.json", "--json")
    assert code == 0, err
    assert cert["certificate"] == theirs["certificate"]
    audit = k.audit(steps=60)
    assert audit["certified"] and not audit["violation"]
    assert audit["worst_found"] <= audit["bound"]
    small = k.reduce(order=400)
    assert small.kind == "state_space"
    assert small.realisation()[0].shape == (400, 400)
    assert small.report["certified"]
    # A model under which the design is not certified: NotCertified from certify(check=True).
    loose = sightline.ErrorModel(slope=0.9, r0=0.05, radius=0.5, delta_ref=0.05, r_ref=0.2,
                                 tracking_states=[0, 2])
    assert not k.certify(loose)["certified"]
    with pytest.raises(sightline.NotCertified):
        k.certify(loose, check=True)


def test_design_bad_input_names_the_array(tmp_path):
    train = np.load(EX / "TRAIN.npz")
    x = train["states"].copy()
    x[3, 1] = np.nan
    with pytest.raises(sightline.BadInput) as e:
        sightline.design(EX / "SYSTEM.toml", {"states": x, "measurements": train["measurements"]},
                         delta_ref=0.03, r_ref=0.07, out=tmp_path / "o")
    assert "states" in str(e.value)
    assert not (tmp_path / "o").exists()
