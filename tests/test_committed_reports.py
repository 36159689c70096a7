"""Every committed study folder was written by the current code from the current spec: its
manifest's format and identity (the sha256 of the spec's content and of every input it
reads) are what the spec gives today, so a spec edited without regenerating its report fails
here; and the default sweep reproduces its committed table to the last bit, provenance
included."""

import glob
import json
import os

import pandas as pd
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
VERSIONS = ("jax", "jaxquad")  # provenance keys that name the software, not the study


def _manifest(folder: str) -> dict:
    with open(os.path.join(ROOT, folder, "manifest.json")) as fh:
        return json.load(fh)


def _study_sha(folder: str) -> str:
    """The identity's sha256 of a study folder (tune, compare, falsify, realism), after
    checking its format marker."""
    from jaxquad.store.manifest import FORMAT

    m = _manifest(folder)
    assert m["format"] == FORMAT, folder
    return m["identity"]["spec_sha256"]


def _folders(pattern: str) -> list[str]:
    found = sorted(glob.glob(os.path.join(ROOT, pattern, "manifest.json")))
    return [os.path.relpath(os.path.dirname(p), ROOT) for p in found]


@pytest.fixture(autouse=True)
def _in_root(monkeypatch):
    monkeypatch.chdir(ROOT)  # the specs' and the realism study's paths are relative


@pytest.mark.parametrize("folder", _folders("reports/sweeps/*"))
def test_sweep_folders_match_their_spec(folder):
    from jaxquad.spec.sweep import load_spec
    from jaxquad.store.parts import FORMAT

    m = _manifest(folder)
    spec = load_spec(f"sweeps/{os.path.basename(folder)}.toml")
    assert m["format"] == FORMAT and m["spec_sha256"] == spec.digest(), folder


@pytest.mark.parametrize("folder", _folders("reports/tuning/*"))
def test_tuning_folders_match_their_spec(folder):
    from jaxquad.spec.tune import load_tune_spec
    from jaxquad.tuning.record import tune_identity

    want = tune_identity(load_tune_spec(f"sweeps/{os.path.basename(folder)}.toml"))
    assert _study_sha(folder) == want["spec_sha256"], folder


@pytest.mark.parametrize("folder", _folders("reports/falsify/*"))
def test_falsify_folders_match_their_spec(folder):
    from jaxquad.studies.falsify_spec import METHODS, falsify_identity, load_falsify_spec

    spec = load_falsify_spec(f"sweeps/{os.path.basename(folder)}.toml")
    assert _study_sha(folder) == falsify_identity(spec, METHODS)["spec_sha256"], folder


def test_the_comparison_and_its_tunings_match_their_specs():
    from jaxquad.studies.compare import compare_identity, load_compare_spec, tuning_spec
    from jaxquad.tuning.record import tune_identity

    spec = load_compare_spec("sweeps/compare_controllers.toml")
    assert _study_sha("reports/compare") == compare_identity(spec)["spec_sha256"]
    for c in spec.controllers:
        want = tune_identity(tuning_spec(spec, c), baselines=False)
        assert _study_sha(f"reports/compare/tuned/{c}") == want["spec_sha256"], c


def test_the_realism_report_and_its_sweeps_match_their_spec():
    from jaxquad.spec.sweep import parse_spec
    from jaxquad.studies import realism
    from jaxquad.studies.realism import realism_identity

    assert _study_sha("reports/realism") == realism_identity()["spec_sha256"]
    runs = realism.configurations()
    assert {c.airframe.name for c in runs} == {"paper", "paper-aero", "crazyflie"}
    for config in runs:
        spec = parse_spec(config.raw, realism.SPEC)
        folder = f"reports/realism/{spec.name}"
        assert _manifest(folder)["spec_sha256"] == spec.digest(), folder


def test_the_default_sweep_reproduces_its_committed_table(tmp_path):
    from jaxquad.cli import main

    out = tmp_path / "quick"
    assert main(["sweep", "sweeps/quick.toml", "--out", str(out), "--no-progress"]) == 0
    new = pd.read_parquet(out / "results.parquet")
    old = pd.read_parquet("reports/sweeps/quick/results.parquet")
    pd.testing.assert_frame_equal(new, old, check_exact=True)

    # and its provenance (settings, gains, spec): a table written by older code (its settings
    # without a field added since) is stale even where its numbers agree. The versions say
    # what wrote it, not what it holds: another jax release is judged by the numbers above.
    def provenance(df):
        return {k: v for k, v in json.loads(df.attrs["jaxquad"]).items() if k not in VERSIONS}

    assert provenance(new) == provenance(old)
