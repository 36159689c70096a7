"""Fault injection on a sweep's output folder: every case ends with the correct table (row by
row against an uninterrupted run) or a one-line error, and no file jaxquad did not write is
ever removed or changed."""

import errno
import hashlib
import json
import os
import shutil
import textwrap
from pathlib import Path

import pandas as pd
import pytest
from test_sweep import SMALL

from jaxquad.errors import ConfigError
from jaxquad.runs.sweep import run_sweep
from jaxquad.spec.sweep import load_spec, parse_spec
from jaxquad.store.lock import LOCK, Lock

# the sweep tests' 12-variant study (3 parts of chunk 5), on a horizon of 50 steps
SPEC = SMALL.replace("T = 0.3", "T = 0.05")


@pytest.fixture(scope="module")
def spec(tmp_path_factory):
    path = tmp_path_factory.mktemp("spec") / "faults.toml"
    path.write_text(textwrap.dedent(SPEC))
    return load_spec(str(path))


@pytest.fixture(scope="module")
def reference(spec, tmp_path_factory):
    return run_sweep(
        spec, out=str(tmp_path_factory.mktemp("ref") / "o"), devices=1, progress=False, report=False
    )


def _run(spec, out, **kw):
    return run_sweep(
        spec,
        out=str(out),
        devices=kw.pop("devices", 1),
        progress=False,
        report=kw.pop("report", False),
        **kw,
    )


def _same(a, b):
    pd.testing.assert_frame_equal(
        a.reset_index(drop=True), b.reset_index(drop=True), check_exact=True
    )


def _digest(path):
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _one_line(exc: ConfigError) -> str:
    text = str(exc.value)
    assert "\n" not in text, text
    return text


def _stopped(spec, out):
    """OUT after a run stopped after its first part (3 parts in the plan)."""
    assert _run(spec, out, stop_after=1) is None
    return os.path.join(out, "parts")


def _user_files(out):
    """A user's own files in OUT and in OUT/parts; returns {path: sha256}."""
    os.makedirs(os.path.join(out, "parts"), exist_ok=True)
    files = {}
    for rel in ("notes.txt", os.path.join("parts", "mine.csv")):
        path = os.path.join(out, rel)
        with open(path, "w") as fh:
            fh.write(f"user data in {rel}\n")
        files[path] = _digest(path)
    return files


def _unchanged(files):
    for path, digest in files.items():
        assert os.path.exists(path) and _digest(path) == digest, path


def test_resume_after_stop_equals_an_uninterrupted_run_and_cleans_temporaries(
    spec, reference, tmp_path
):
    out = tmp_path / "o"
    parts = _stopped(spec, out)
    for name in ("part-00001.parquet.tmp-99999", "part-00002.json.tmp-12"):
        Path(parts, name).touch()
    Path(out, "results.parquet.tmp-77").touch()
    _same(_run(spec, out, resume=True), reference)
    left = [n for d in (out, parts) for n in os.listdir(d) if ".tmp-" in n]
    assert left == []


def test_resume_with_another_device_count(spec, reference, tmp_path):
    out = tmp_path / "o"
    _stopped(spec, out)
    _same(_run(spec, out, resume=True, devices=3), reference)


@pytest.mark.parametrize("fault", ["flip", "truncate", "swap", "copy-with-record"])
def test_damaged_parts_are_run_again_on_resume(spec, reference, tmp_path, capsys, fault):
    out = tmp_path / "o"
    _run(spec, out)
    parts = os.path.join(out, "parts")
    p0, p1 = Path(parts, "part-00000.parquet"), Path(parts, "part-00001.parquet")
    if fault == "flip":
        data = bytearray(p0.read_bytes())
        data[len(data) // 2] ^= 0xFF
        p0.write_bytes(bytes(data))
    elif fault == "truncate":
        data = p0.read_bytes()
        p0.write_bytes(data[: len(data) // 2])
    elif fault == "swap":
        a, b = p0.read_bytes(), p1.read_bytes()
        p0.write_bytes(b)
        p1.write_bytes(a)
    else:  # a part and its record copied over another
        shutil.copy(p1, p0)
        shutil.copy(p1.with_suffix(".json"), p0.with_suffix(".json"))
    _same(_run(spec, out, resume=True), reference)
    assert "part-00000.parquet fails verification" in capsys.readouterr().err
    _same(pd.read_parquet(os.path.join(out, "results.parquet")), reference)


def test_deleted_manifest_resume_reuses_verified_parts(spec, reference, tmp_path):
    out = tmp_path / "o"
    _stopped(spec, out)
    os.remove(os.path.join(out, "manifest.json"))
    _same(_run(spec, out, resume=True), reference)


def test_deleted_manifest_of_a_finished_run_resumes_its_results_proven_by_content(
    spec, reference, tmp_path
):
    out = tmp_path / "o"
    _run(spec, out)
    os.remove(os.path.join(out, "manifest.json"))
    # results.parquet equals the merge of the verified parts: jaxquad's, proven by content
    _same(_run(spec, out, resume=True), reference)


def test_deleted_manifest_names_every_unprovable_file_in_one_error_with_one_mv_line(
    spec, reference, tmp_path
):
    import subprocess

    out = tmp_path / "o"
    _run(spec, out, report=True)
    os.remove(os.path.join(out, "manifest.json"))
    before = {
        n: _digest(os.path.join(out, n))
        for n in os.listdir(out)
        if os.path.isfile(os.path.join(out, n)) and n != LOCK
    }
    with pytest.raises(ConfigError) as exc:
        _run(spec, out, resume=True, report=True)
    text = _one_line(exc)
    report = [n for n in before if n.endswith((".png", ".md", ".csv"))]
    assert len(report) >= 3 and all(os.path.join(out, n) in text for n in report), text
    assert "results.parquet (" not in text  # recognised, not a blocker
    _unchanged({os.path.join(out, n): d for n, d in before.items()})
    mv = text.split("move them away (")[1].split(") or use")[0]
    subprocess.run(mv, shell=True, check=True)
    _same(_run(spec, out, resume=True, report=True), reference)
    aside = f"{out}.moved-aside"
    _unchanged({os.path.join(aside, n): before[n] for n in report})


@pytest.mark.parametrize("flags", [{}, {"force": True}, {"resume": True}])
def test_a_foreign_manifest_is_never_touched(spec, tmp_path, flags):
    out = tmp_path / "site"
    os.makedirs(out)
    foreign = os.path.join(out, "manifest.json")
    with open(foreign, "w") as fh:
        json.dump({"name": "my-web-app", "icons": []}, fh)
    files = {foreign: _digest(foreign), **_user_files(out)}
    with pytest.raises(ConfigError) as exc:
        _run(spec, out, **flags)
    assert "not written by this version of jaxquad" in _one_line(exc)
    _unchanged(files)
    assert not os.path.exists(os.path.join(out, "results.parquet"))


def test_user_files_survive_force_runs_and_kills(spec, reference, tmp_path):
    out = tmp_path / "o"
    files = _user_files(out)
    with pytest.raises(ConfigError, match="is not a jaxquad sweep folder"):
        _run(spec, out)  # without --force: refused
    assert _run(spec, out, force=True, stop_after=0) is None  # killed before its first part
    _same(_run(spec, out), reference)  # rerun without flags
    _unchanged(files)
    other = parse_spec({**_raw(), "seed": 6}, "other.toml")
    _run(other, out, force=True, report=True)  # --force onto another spec
    _unchanged(files)
    manifest = json.loads(Path(out, "manifest.json").read_text())
    assert manifest["spec"] == "other" and "summary.md" in manifest["files"]
    _same(_run(spec, out, force=True), reference)  # and back: old report files removed
    assert not os.path.exists(os.path.join(out, "summary.md"))
    _unchanged(files)


def _raw():
    import tomllib

    return tomllib.loads(textwrap.dedent(SPEC))


def test_a_part_file_jaxquad_did_not_write_is_refused(spec, tmp_path):
    out = tmp_path / "o"
    os.makedirs(os.path.join(out, "parts"))
    mine = os.path.join(out, "parts", "part-00001.parquet")
    Path(mine).write_text("not a parquet file of jaxquad's")
    with pytest.raises(ConfigError) as exc:
        _run(spec, out, force=True)
    assert (
        "part-00001.parquet exists and jaxquad cannot verify that it wrote it (not written by jaxquad: no record part-00001.json)"
        in _one_line(exc)
    )
    _unchanged({mine: _digest(mine)})


def test_a_changed_report_file_is_refused_not_deleted(spec, tmp_path):
    out = tmp_path / "o"
    _run(spec, out, report=True)
    summary = os.path.join(out, "summary.md")
    with open(summary, "a") as fh:
        fh.write("\nmy notes on this study\n")
    with pytest.raises(ConfigError) as exc:
        _run(parse_spec({**_raw(), "seed": 6}, "other.toml"), out, force=True)
    assert "was changed since jaxquad wrote it" in _one_line(exc)
    _unchanged({summary: _digest(summary)})
    assert os.path.exists(os.path.join(out, "results.parquet"))  # nothing deleted


def test_a_second_run_into_a_locked_out_is_refused(spec, tmp_path):
    out = tmp_path / "o"
    os.makedirs(out)
    holder = Lock(str(out))
    holder.acquire()  # another run holds OUT
    try:
        with pytest.raises(ConfigError) as exc:
            _run(spec, out, force=True)
        assert "is in use by another jaxquad run (pid" in _one_line(exc)
    finally:
        holder.release()
    assert not os.path.exists(os.path.join(out, "manifest.json"))


@pytest.mark.parametrize("err", [errno.ENOSPC, errno.EROFS])
def test_file_system_errors_are_one_line_and_leave_no_temporaries(spec, tmp_path, monkeypatch, err):
    out = tmp_path / "o"
    real = pd.DataFrame.to_parquet

    def failing(self, path, *a, **kw):
        if "part-00001" in str(path):
            real(self, path, *a, **kw)  # half written, then the disk is full
            raise OSError(err, os.strerror(err))
        return real(self, path, *a, **kw)

    monkeypatch.setattr(pd.DataFrame, "to_parquet", failing)
    with pytest.raises(ConfigError) as exc:
        _run(spec, out)
    assert os.strerror(err) in _one_line(exc) and "part-00001.parquet" in str(exc.value)
    assert [n for n in os.listdir(os.path.join(out, "parts")) if ".tmp-" in n] == []
    assert not os.path.exists(os.path.join(out, "parts", "part-00001.parquet"))


@pytest.mark.parametrize("name", ["/etc", "../../elsewhere", "a/b", "..", "x" * 101, ""])
def test_spec_names_are_plain_file_names(name):
    raw = {**_raw(), "name": name}
    if name == "":
        raw["name"] = 5  # not a string at all
    with pytest.raises(ConfigError, match="name: value .* is not a plain file name"):
        parse_spec(raw, "s.toml")


def test_seeds_jax_would_truncate_are_refused():
    from jaxquad import Params, simulate

    with pytest.raises(ConfigError, match="seed: value 4294967296 is out of range"):
        parse_spec({**_raw(), "seed": 2**32}, "s.toml")
    with pytest.raises(ConfigError, match="seed"):
        simulate(Params(), seed=2**32)
    assert parse_spec({**_raw(), "seed": 2**32 - 1}, "s.toml").seed == 2**32 - 1
