"""A resume trusts nothing it cannot verify and rewrites nothing it need not: a part whose
values were edited and whose record's sha256 was recomputed is flown again (it no longer
matches the hash the manifest recorded at the merge), and a resume of a finished folder
whose files all verify leaves every byte as it was (``redraw`` draws the report again)."""

import hashlib
import json
import os

import pandas as pd

from jaxquad.runs.sweep import run_sweep
from jaxquad.spec.sweep import parse_spec

RAW = {"T": 0.05, "chunk": 2, "grid": {"gains.z.lambda": [30.0, 60.0, 90.0]}}


def _hashes(folder):
    out = {}
    for root, _, files in os.walk(folder):
        for f in files:
            if f != ".jaxquad.lock":
                path = os.path.join(root, f)
                out[os.path.relpath(path, folder)] = hashlib.sha256(
                    open(path, "rb").read()
                ).hexdigest()
    return out


def test_a_forged_part_with_a_recomputed_record_is_flown_again(tmp_path):
    spec = parse_spec(RAW, str(tmp_path / "s.toml"))
    out = str(tmp_path / "out")
    first = run_sweep(spec, out=out, devices=1, progress=False)
    part = os.path.join(out, "parts", "part-00000.parquet")
    forged = pd.read_parquet(part)
    forged["z.ISE"] = 123.0
    forged.to_parquet(part, index=False)
    record = part.replace(".parquet", ".json")
    rec = json.load(open(record))
    rec["sha256"] = hashlib.sha256(open(part, "rb").read()).hexdigest()
    json.dump(rec, open(record, "w"))
    again = run_sweep(spec, out=out, devices=1, progress=False, resume=True)
    assert again.attrs["simulated_variants"] == 2  # the forged part's two variants
    assert (again["z.ISE"] != 123.0).all()
    pd.testing.assert_frame_equal(first, again, check_like=True)


def test_a_resume_of_a_finished_folder_rewrites_nothing_unless_asked(tmp_path):
    spec = parse_spec(RAW, str(tmp_path / "s.toml"))
    out = str(tmp_path / "out")
    first = run_sweep(spec, out=out, devices=1, progress=False)
    before = _hashes(out)
    again = run_sweep(spec, out=out, devices=1, progress=False, resume=True)
    assert _hashes(out) == before and again.attrs["rewritten"] is False
    pd.testing.assert_frame_equal(first, again, check_like=True)
    redrawn = run_sweep(spec, out=out, devices=1, progress=False, resume=True, redraw=True)
    assert "rewritten" not in redrawn.attrs
    after = _hashes(out)
    assert after["results.parquet"] == before["results.parquet"]
    assert after["summary.md"] != before["summary.md"]  # says it simulated nothing
