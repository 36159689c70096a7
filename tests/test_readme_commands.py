"""The README's quick study commands run as written and leave the tracked tree as it was:
a study's default OUT is under ``runs/`` (git-ignored), and ``--resume`` of the committed
quick sweep verifies it and rewrites nothing."""

import os
import shutil
import subprocess

import pytest

from jaxquad.cli import main

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _git_status() -> str | None:
    try:
        out = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=all"],
            cwd=ROOT,
            capture_output=True,
            text=True,
            check=True,
        )
    except (OSError, subprocess.CalledProcessError):
        return None
    return out.stdout


def test_a_study_without_out_writes_under_runs_never_reports(tmp_path, monkeypatch):
    os.makedirs(tmp_path / "sweeps")
    shutil.copy(os.path.join(ROOT, "sweeps", "quick.toml"), tmp_path / "sweeps")
    monkeypatch.chdir(tmp_path)
    assert main(["sweep", "sweeps/quick.toml", "--no-progress"]) == 0
    assert os.path.isfile(tmp_path / "runs" / "sweeps" / "quick" / "results.parquet")
    assert not os.path.exists(tmp_path / "reports")
    # the README's command, run again as written, is refused rather than mixing runs
    assert main(["sweep", "sweeps/quick.toml", "--no-progress"]) == 2


def test_the_readme_verification_of_the_committed_sweep_leaves_git_status_clean(monkeypatch):
    before = _git_status()
    if before is None:
        pytest.skip("not a git checkout")
    readme = " ".join(open(os.path.join(ROOT, "README.md")).read().split())
    command = "jaxquad sweep sweeps/quick.toml --out reports/sweeps/quick --resume"
    assert command in readme
    monkeypatch.chdir(ROOT)
    args = command.split()[1:]
    assert main([*args, "--no-progress"]) == 0
    assert _git_status() == before
    assert "/runs/" in open(os.path.join(ROOT, ".gitignore")).read().split()
