"""SIGINT and SIGTERM stop a run within seconds wherever they arrive, with no traceback, and a
sweep so stopped resumes; a long rollout run in segments (so that it can stop between them)
gives the same numbers, to the last bit, as one scan."""

import os
import signal
import subprocess
import sys
import time

import jax
import numpy as np

from jaxquad.sim import batch
from jaxquad.sim.settings import Settings

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_segments_of_a_rollout_are_bit_identical_to_one_scan(monkeypatch):
    settings = Settings(T=0.5)
    overrides = {"plant.m": np.linspace(0.4, 0.6, 16), "noise.z": np.full(16, 1e-3)}
    whole = batch.simulate_batch(overrides, settings=settings, seed=7)
    # 500 samples in segments of 200: the last, of 100, does not divide the horizon
    monkeypatch.setattr(batch, "segment_length", lambda *a, **k: 200)
    parts = batch.simulate_batch(overrides, settings=settings, seed=7)
    for a, b in zip(jax.tree.leaves(whole), jax.tree.leaves(parts), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_segment_length_is_one_call_for_common_horizons_and_bounded_beyond():
    assert batch.segment_length(Settings(T=60.0), 8192) == 60_000
    long = Settings(T=3000.0)
    for rows in (1, 16, 512, 8192):
        length = batch.segment_length(long, rows)
        assert long.n_ctrl % length == 0  # one compiled shape
        fixed, per_row = batch.STEP_COST_S["cpu"]
        assert 0.4 < length * (fixed + per_row * rows) <= batch.SEGMENT_S
    assert batch.segment_length(Settings(T=3000.0, record_every=10), 16) == long.n_ctrl


def _spec(tmp_path, T, values):
    spec = tmp_path / "spec.toml"
    spec.write_text(
        f'name = "sig"\nreference = "attitude"\nT = {T}\ndt = 1e-3\nchunk = 16\n'
        f'[grid]\n"plant.m" = {values}\n'
    )
    return str(spec)


def _start(*argv):
    env = {**os.environ, "JAXQUAD_NO_CACHE": "1"}
    return subprocess.Popen(
        [sys.executable, "-m", "jaxquad.cli", *argv],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _wait_for(path, proc, timeout=60):
    t0 = time.time()
    while not os.path.exists(path):
        assert proc.poll() is None, proc.communicate()
        assert time.time() - t0 < timeout
        time.sleep(0.05)


def _stop(proc, sig):
    """Send ``sig``; returns (seconds until the process ended, status, stderr)."""
    t0 = time.time()
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=30)
    return time.time() - t0, proc.returncode, err


def test_a_long_horizon_sweep_stops_within_seconds_on_sigterm(tmp_path):
    out = tmp_path / "out"
    proc = _start("sweep", _spec(tmp_path, 3000.0, [0.5, 0.55]), "--out", str(out))
    _wait_for(out / "manifest.json", proc)
    time.sleep(6)  # past the compile (or in it: the watchdog's path), into the segments
    took, status, err = _stop(proc, signal.SIGTERM)
    assert status == 130 and "Traceback" not in err, err
    assert f"--out {out} --resume" in err
    assert took < 8, took  # one chunk of this sweep runs ~30 s


def test_an_interrupted_sweep_resumes(tmp_path):
    from jaxquad.cli import main

    out = tmp_path / "out"
    spec = _spec(tmp_path, 0.5, [0.5, 0.55, 0.6] * 10)
    proc = _start("sweep", spec, "--out", str(out), "--no-progress")
    _wait_for(out / "manifest.json", proc)
    took, status, err = _stop(proc, signal.SIGINT)
    assert status == 130 and "Traceback" not in err and "--resume" in err, err
    # the resume in this process (the command line's code path, one process start fewer)
    assert main(["sweep", spec, "--out", str(out), "--resume", "--no-progress"]) == 0
    assert (out / "results.parquet").exists()


def test_ctrl_c_during_the_imports_is_no_traceback():
    proc = _start("simulate")  # imports jax first (keys and vehicles print without it)
    time.sleep(0.3)  # importing jax
    took, status, err = _stop(proc, signal.SIGINT)
    assert status == 130 and "Traceback" not in err and "interrupted" in err, err
