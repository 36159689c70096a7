"""Every study's output folder under one discipline (jaxquad.store.folder): tune, compare,
falsify and report realism take the lock, record what they write, never touch a user's file,
refuse results whose inputs changed, and resume or start over with the same flags.

The optimiser and its held-out comparison are replaced by fakes here (the tuning tests run
the real ones): what is tested is the folder, so every test takes seconds."""

import hashlib
import json
import os
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from tiny_tuning import COMPARE_TUNE as TUNE
from tiny_tuning import stand_in_comparison, tiny_tune_raw

from jaxquad.errors import ConfigError
from jaxquad.runs import tune as tuning
from jaxquad.spec.tune import parse_tune_spec
from jaxquad.store.lock import Lock


def _digest(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _one_line(exc) -> str:
    text = str(exc.value)
    assert "\n" not in text, text
    return text


class FakeTuner:
    """Stands in for the optimiser, the held-out comparison and the report's drawing;
    counts the tunings and can raise in the report (an interruption)."""

    def __init__(self, monkeypatch):
        self.tunings = 0
        self.interrupt_report = False
        monkeypatch.setattr(tuning, "tune", self.tune)
        monkeypatch.setattr(tuning, "compare", self.compare)
        import jaxquad.reports.tuning as report

        monkeypatch.setattr(report, "write_report", self.write_report)

    def tune(self, spec, progress=None, devices=None, study=None):
        self.tunings += 1
        gains = np.array([10.0 + self.tunings + i for i in range(len(spec.keys))])
        history = [{"step": 0, "objective": 1.0, "true_objective": 1.0, "grad_norm": 0.1}]
        return tuning.TuneResult(list(spec.keys), gains, history, rollouts=6, wall_s=0.5)

    def compare(self, spec, result, devices=None, baselines=True, progress=None):
        return stand_in_comparison(spec, result)

    def write_report(self, spec, result, comparison, out):
        Path(out, "convergence.png").write_bytes(b"png of " + result.gains.tobytes())
        if self.interrupt_report:
            raise KeyboardInterrupt
        Path(out, "summary.md").write_text(f"# Tuning\n\ngains {result.gains.tolist()}\n")


def _tune_spec(path, **tune):
    raw = tiny_tune_raw(**tune)
    return parse_tune_spec(raw, str(path))


@pytest.fixture
def fake(monkeypatch):
    return FakeTuner(monkeypatch)


# ----------------------------------------------------------------------------- tune
def test_a_tuning_writes_a_manifest_and_resume_reuses_only_what_verifies(tmp_path, fake):
    spec, out = _tune_spec(tmp_path / "t.toml"), str(tmp_path / "out")
    result, _ = tuning.run_tuning(spec, out, progress=None)
    names = {"gains.toml", "tuning.json", "summary.md", "convergence.png"}
    assert names <= set(os.listdir(out))
    manifest = json.loads(Path(out, "manifest.json").read_text())
    assert manifest["kind"] == "tune" and set(manifest["files"]) == names
    assert all(manifest["files"][n] == _digest(Path(out, n)) for n in names)
    with pytest.raises(ConfigError, match="use resume=True to continue it or force=True"):
        tuning.run_tuning(spec, out, progress=None)  # no flags: refused
    written = Path(out, "manifest.json").read_bytes()
    again, held = tuning.run_tuning(spec, out, progress=None, resume=True)
    assert fake.tunings == 1  # reused, not tuned again
    # a finished study resumed leaves its manifest as it was, byte for byte (files in name
    # order, however the run wrote them)
    assert Path(out, "manifest.json").read_bytes() == written
    assert list(manifest["files"]) == sorted(manifest["files"])
    np.testing.assert_array_equal(again.gains, result.gains)
    assert held.heldout_objective == [2.0, 1.0]
    tuning.run_tuning(spec, out, progress=None, force=True)
    assert fake.tunings == 2


def test_an_interrupted_tuning_report_is_redrawn_on_resume_without_tuning_again(tmp_path, fake):
    spec, out = _tune_spec(tmp_path / "t.toml"), str(tmp_path / "out")
    fake.interrupt_report = True
    with pytest.raises(KeyboardInterrupt):
        tuning.run_tuning(spec, out, progress=None)
    assert not os.path.exists(os.path.join(out, "summary.md"))
    assert [n for n in os.listdir(out) if "staging" in n or ".tmp-" in n] == []
    fake.interrupt_report = False
    tuning.run_tuning(spec, out, progress=None, resume=True)
    assert fake.tunings == 1 and os.path.exists(os.path.join(out, "summary.md"))
    # and --force after the same interruption starts over
    other = str(tmp_path / "other")
    fake.interrupt_report = True
    with pytest.raises(KeyboardInterrupt):
        tuning.run_tuning(spec, other, progress=None)
    fake.interrupt_report = False
    tuning.run_tuning(spec, other, progress=None, force=True)
    assert fake.tunings == 3


def test_a_resume_of_an_edited_tuning_spec_is_refused(tmp_path, fake):
    path = tmp_path / "t.toml"
    out = str(tmp_path / "out")
    tuning.run_tuning(_tune_spec(path), out, progress=None)
    edited = _tune_spec(path, steps=7)  # same path, other content
    with pytest.raises(ConfigError) as exc:
        tuning.run_tuning(edited, out, progress=None, resume=True)
    assert "resume=True: " in _one_line(exc) and "holds a run of a different spec" in str(exc.value)
    assert fake.tunings == 1


@pytest.mark.parametrize("name", ["gains.toml", "summary.md"])
def test_a_users_file_in_a_tuning_folder_is_refused_before_tuning(tmp_path, fake, name):
    out = tmp_path / "out"
    out.mkdir()
    mine = out / name
    mine.write_text("my own file\n")
    before = _digest(mine)
    for flags in ({}, {"force": True}, {"resume": True}):
        with pytest.raises(ConfigError) as exc:
            tuning.run_tuning(_tune_spec(tmp_path / "t.toml"), str(out), progress=None, **flags)
        assert _digest(mine) == before
    assert f"{mine} exists and jaxquad cannot verify that it wrote it" in _one_line(exc)
    assert fake.tunings == 0  # refused before anything ran


def test_a_second_tuning_into_the_same_folder_is_refused_by_the_lock(tmp_path, fake, monkeypatch):
    spec, out = _tune_spec(tmp_path / "t.toml"), str(tmp_path / "out")
    seen = []
    first = fake.tune

    def tune_and_start_another(spec, progress=None, devices=None, study=None):
        with pytest.raises(ConfigError) as exc:  # a second run while the first one tunes
            tuning.run_tuning(spec, out, progress=None, force=True)
        seen.append(_one_line(exc))
        return first(spec, progress, devices)

    monkeypatch.setattr(tuning, "tune", tune_and_start_another)
    tuning.run_tuning(spec, out, progress=None)
    assert "is in use by another jaxquad run (pid" in seen[0]
    assert fake.tunings == 1


def test_a_held_lock_refuses_the_command_line_tune(tmp_path, fake, capsys):
    from jaxquad.cli import main

    spec = tmp_path / "t.toml"
    spec.write_text(
        'T = 0.3\n[montecarlo]\nsamples = 3\n[montecarlo.fields]\n"plant.m" = '
        '{ dist = "uniform", low = 0.8, high = 1.2, relative = true }\n'
        "[objective.z]\nITAE = 1.0\n"
    )
    out = tmp_path / "out"
    out.mkdir()
    holder = Lock(str(out))
    holder.acquire()
    try:
        assert main(["tune", str(spec), "--out", str(out)]) == 2
    finally:
        holder.release()
    assert "--out: " in capsys.readouterr().err and fake.tunings == 0


# ----------------------------------------------------------------------------- compare


def _compare_spec(tmp_path, tune=TUNE):
    from jaxquad.studies.compare import parse_compare_spec

    (tmp_path / "tune.toml").write_text(tune)
    raw = {
        "T": 0.2,
        "seed": 5,
        "montecarlo": {
            "samples": 2,
            "fields": {"plant.m": {"dist": "uniform", "low": 0.8, "high": 1.2, "relative": True}},
        },
        "compare": {"controllers": ["smc-sat"], "dt_ctrl": [1e-3], "tune": "tune.toml"},
    }
    return parse_compare_spec(raw, str(tmp_path / "c.toml"))


def test_compare_records_its_files_and_refuses_a_planted_gains_file(tmp_path, fake):
    from jaxquad.runs.compare import run_compare
    from jaxquad.studies.compare import COMPARE_FILES

    spec, out = _compare_spec(tmp_path), tmp_path / "out"
    planted = out / "tuned" / "smc-sat" / "gains.toml"
    planted.parent.mkdir(parents=True)
    planted.write_text("[z]\nlambda = 1e6\n")
    before = _digest(planted)
    with pytest.raises(ConfigError, match="smc-sat exists and is not a jaxquad tune folder"):
        run_compare(spec, str(out), progress=lambda line: None)
    for flags in ({"resume": True}, {"force": True}):  # never trusted, never overwritten
        with pytest.raises(ConfigError) as exc:
            run_compare(spec, str(out), progress=lambda line: None, **flags)
        assert f"{planted} exists and jaxquad cannot verify" in _one_line(exc)
    assert _digest(planted) == before and fake.tunings == 0
    planted.unlink()
    df = run_compare(spec, str(out), progress=lambda line: None)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["kind"] == "compare" and set(manifest["files"]) == set(COMPARE_FILES)
    assert len(df) == 2 * 2 and fake.tunings == 1  # (tuned, default) x plants


def test_compare_after_an_edited_tuning_spec_is_refused_on_resume_and_retuned_on_force(
    tmp_path, fake
):
    from jaxquad.runs.compare import run_compare

    out = str(tmp_path / "out")
    lines = []
    first = run_compare(_compare_spec(tmp_path), out, progress=lines.append)
    again = run_compare(_compare_spec(tmp_path), out, progress=lines.append, resume=True)
    assert fake.tunings == 1 and any("reused" in line for line in lines)
    pd.testing.assert_frame_equal(first, again)
    edited = _compare_spec(tmp_path, TUNE.replace("steps = 1", "steps = 2"))  # same path
    with pytest.raises(ConfigError, match="holds a run of a different spec"):
        run_compare(edited, out, progress=lines.append, resume=True)
    assert fake.tunings == 1
    run_compare(edited, out, progress=lines.append, force=True)
    assert fake.tunings == 2


def test_an_interrupted_compare_report_is_redrawn_on_resume(tmp_path, fake, monkeypatch):
    import jaxquad.reports.compare as report
    from jaxquad.runs.compare import run_compare

    spec, out = _compare_spec(tmp_path), tmp_path / "out"
    real = report.write_report

    def interrupted(spec, df, folder):
        real(spec, df, folder)
        raise KeyboardInterrupt  # after the table is written, the figures drawn

    monkeypatch.setattr(report, "write_report", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run_compare(spec, str(out), progress=lambda line: None)
    assert (out / "results.parquet").exists() and not (out / "summary.md").exists()
    monkeypatch.setattr(report, "write_report", real)
    df = run_compare(spec, str(out), progress=lambda line: None, resume=True)
    pd.testing.assert_frame_equal(df, pd.read_parquet(out / "results.parquet"))
    assert (out / "summary.md").exists() and fake.tunings == 1


@pytest.mark.parametrize("name", ["summary.md", "table.csv"])
def test_a_users_file_in_a_compare_folder_is_left_alone_and_refused_first(tmp_path, fake, name):
    from jaxquad.runs.compare import run_compare

    out = tmp_path / "out"
    out.mkdir()
    mine = out / name
    mine.write_text("mine\n")
    with pytest.raises(ConfigError, match="exists and jaxquad cannot verify"):
        run_compare(_compare_spec(tmp_path), str(out), progress=lambda line: None, force=True)
    assert mine.read_text() == "mine\n" and fake.tunings == 0


@pytest.mark.parametrize("command", ["tune", "compare", "falsify"])
def test_resume_and_force_parse_on_every_study_command(command):
    from jaxquad.cli import build_parser

    args = build_parser().parse_args([command, "x.toml", "--resume", "--force"])
    assert args.resume and args.force
    args = build_parser().parse_args(["report", "realism", "--resume"])
    assert args.resume and not args.force


# ----------------------------------------------------------------------------- falsify
def _falsify_spec():
    from jaxquad.studies.falsify_spec import parse_falsify_spec

    return parse_falsify_spec(
        {
            "name": "fz",
            "T": 0.2,
            "seed": 4,
            "falsify": {"budget": 12, "screen": 4, "starts": 2, "keep": 2},
            "objective": {"z": {"ITAE": 1.0}},
            "box": {"plant.m": {"low": 0.7, "high": 1.3, "relative": True}},
        }
    )


def test_falsify_resumes_from_its_table_after_an_interrupted_report(tmp_path, monkeypatch):
    import jaxquad.reports.falsify as report
    from jaxquad.runs import falsify

    spec, out = _falsify_spec(), tmp_path / "out"
    real, runs = report.draw_report, []
    real_falsify = falsify.falsify

    def counted(*a, **kw):
        runs.append(1)
        return real_falsify(*a, **kw)

    def interrupted(spec, df, folder):
        real(spec, df, folder)
        raise KeyboardInterrupt

    monkeypatch.setattr(falsify, "falsify", counted)
    monkeypatch.setattr(report, "draw_report", interrupted)
    with pytest.raises(KeyboardInterrupt):
        falsify.run_falsify(spec, str(out), ["montecarlo"], progress=lambda line: None)
    assert (out / "worst.parquet").exists() and not (out / "worst.png").exists()
    monkeypatch.setattr(report, "draw_report", real)
    with pytest.raises(ConfigError, match="use resume=True to continue it or force=True"):
        falsify.run_falsify(spec, str(out), ["montecarlo"], progress=lambda line: None)
    df = falsify.run_falsify(spec, str(out), ["montecarlo"], progress=print, resume=True)
    assert len(runs) == 1 and {"summary.md", "worst.png"} <= set(os.listdir(out))
    pd.testing.assert_frame_equal(df, pd.read_parquet(out / "worst.parquet"))
    # another method list is another run: refused on resume
    with pytest.raises(ConfigError, match="holds a run of a different spec"):
        falsify.run_falsify(spec, str(out), ["cmaes"], progress=lambda line: None, resume=True)


def test_a_users_worst_png_is_left_alone_and_the_run_refused_before_it_searches(
    tmp_path, monkeypatch, capsys
):
    from jaxquad.cli import main
    from jaxquad.runs import falsify

    def never(*a, **kw):
        raise AssertionError("searched before the folder was checked")

    monkeypatch.setattr(falsify, "falsify", never)
    out = tmp_path / "out"
    out.mkdir()
    mine = out / "worst.png"
    mine.write_bytes(b"my own figure")
    with pytest.raises(ConfigError, match="worst.png exists and jaxquad cannot verify"):
        falsify.run_falsify(_falsify_spec(), str(out), progress=None, force=True)
    path = tmp_path / "fz.toml"
    path.write_text(
        'name = "fz"\nT = 0.2\n[falsify]\nbudget = 12\nscreen = 4\nstarts = 2\n'
        "[objective.z]\nITAE = 1.0\n[box]\n"
        '"plant.m" = { low = 0.7, high = 1.3, relative = true }\n'
    )
    assert main(["falsify", str(path), "--out", str(out), "--resume"]) == 2
    err = capsys.readouterr().err
    assert "jaxquad: error: --out: " in err and "use another --out" in err
    assert mine.read_bytes() == b"my own figure"


# ----------------------------------------------------------------------------- realism
def test_a_users_readme_in_the_realism_folder_is_refused_before_anything_runs(
    tmp_path, monkeypatch, capsys
):
    from jaxquad.cli import main
    from jaxquad.runs import realism

    def never(*a, **kw):
        raise AssertionError("ran before the folder was checked")

    monkeypatch.setattr(realism, "wind_runs", never)
    out = tmp_path / "realism"
    out.mkdir()
    (out / "README.md").write_text("my notes\n")
    for flags in ([], ["--force"], ["--resume"]):
        assert main(["report", "realism", "--out", str(out), *flags]) in (2,)
    assert (out / "README.md").read_text() == "my notes\n"
    assert "README.md" in capsys.readouterr().err
    assert main(["report", "paper", "--out", str(tmp_path / "p"), "--resume"]) == 2
    assert "--resume: only for jaxquad report realism" in capsys.readouterr().err
