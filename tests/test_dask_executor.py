"""Sweeps on a Dask cluster (``executor="dask"``): the same table as in this process, a worker
killed mid-chunk, resume across executors, the flags' checks, dask never imported locally.

One local cluster (two worker processes, one thread each) serves the module: each worker
imports jax and compiles the sweep tests' 12-variant study (3 parts of chunk 5) once."""

import os
import signal
import subprocess
import sys
import textwrap

import pandas as pd
import pytest
from test_sweep import SMALL, _same

from jaxquad.cli import main
from jaxquad.errors import ConfigError
from jaxquad.runs.sweep import run_sweep
from jaxquad.spec.sweep import load_spec
from jaxquad.store.parts import Store

distributed = pytest.importorskip("distributed")

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _files(out) -> list[str]:
    """Every file under OUT, relative (the lock released: none of it a leftover)."""
    return sorted(os.path.relpath(os.path.join(d, f), out) for d, _, fs in os.walk(out) for f in fs)


def _parts(out) -> list[str]:
    return [f for f in _files(out) if f.endswith(".parquet") and f.startswith("parts")]


@pytest.fixture(scope="module")
def spec(tmp_path_factory):
    path = tmp_path_factory.mktemp("spec") / "small.toml"
    path.write_text(textwrap.dedent(SMALL))
    return load_spec(str(path))


@pytest.fixture(scope="module")
def client():
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0"
        ) as cluster,
        distributed.Client(cluster) as c,
    ):
        yield c


@pytest.fixture(scope="module")
def local(spec, tmp_path_factory):
    """The study run in this process: (its table, its OUT)."""
    out = str(tmp_path_factory.mktemp("local") / "out")
    return run_sweep(spec, out=out, progress=False, report=False), out


def _quick_cli(out, *flags):
    """``jaxquad sweep sweeps/quick.toml`` in a fresh process; returns its completed process
    (stdout ends with whether ``distributed`` was imported)."""
    code = (
        "import sys; from jaxquad.cli import main; "
        f"rc = main(['sweep', 'sweeps/quick.toml', '--out', {out!r}, '--no-progress', "
        f"*{list(flags)!r}]); "
        "print('distributed imported:', 'distributed' in sys.modules); sys.exit(rc)"
    )
    env = dict(os.environ, PYTHONPATH=ROOT, XLA_FLAGS="")
    return subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True
    )


@pytest.fixture(scope="module")
def quick_local(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("quick") / "local")
    proc = _quick_cli(out)
    assert proc.returncode == 0, proc.stderr
    return out, proc


def test_the_local_runner_imports_neither_dask_nor_distributed(quick_local):
    _, proc = quick_local
    assert proc.stdout.strip().endswith("distributed imported: False"), proc.stdout


def test_quick_toml_on_two_dask_workers_equals_the_in_process_run(
    quick_local, tmp_path, monkeypatch, capsys
):
    local_out, _ = quick_local
    out = str(tmp_path / "dask")
    # the command line in this process (a process start fewer): the cluster it opens is its
    # own, its worker processes compile the study
    monkeypatch.chdir(ROOT)
    flags = ["--out", out, "--no-progress", "--executor", "dask", "--workers", "2"]
    assert main(["sweep", "sweeps/quick.toml", *flags]) == 0
    err = capsys.readouterr().err
    assert "local cluster of 2 worker processes" in err
    assert "dashboard" in err
    _same(
        pd.read_parquet(os.path.join(local_out, "results.parquet")),
        pd.read_parquet(os.path.join(out, "results.parquet")),
    )
    assert _files(out) == _files(local_out)


def test_a_client_passed_in_gives_the_in_process_table_and_files(
    spec, client, local, tmp_path, capsys
):
    table, local_out = local
    out = str(tmp_path / "dask")
    got = run_sweep(spec, out=out, report=False, executor="dask", client=client)
    _same(got, table)
    _same(pd.read_parquet(os.path.join(out, "results.parquet")), table)
    assert _files(out) == _files(local_out)
    assert "3/3 parts" in capsys.readouterr().err  # the client's bar counts parts


def test_the_cli_on_a_running_scheduler_gives_the_in_process_table(
    spec, client, local, tmp_path, capsys
):
    table, _ = local
    out = str(tmp_path / "cli")
    address = client.scheduler.address
    flags = ["--executor", "dask", "--scheduler", address, "--no-progress"]
    assert main(["sweep", spec.path, "--out", out, *flags]) == 0
    assert f"jaxquad: Dask: the scheduler at {address}" in capsys.readouterr().err
    _same(pd.read_parquet(os.path.join(out, "results.parquet")), table)


def _slow_chunks(seconds):
    """A function for ``client.run``: each chunk task on that worker sleeps ``seconds``
    first (``seconds=None`` restores the task), so that a kill lands mid-chunk."""

    def patch():
        import time

        import jaxquad.runs.dask_executor as ex

        original = getattr(ex, "_original_compute_chunk", ex.compute_chunk)
        ex._original_compute_chunk = original
        if seconds is None:
            ex.compute_chunk = original
            return

        def slow(*args):
            time.sleep(seconds)
            return original(*args)

        ex.compute_chunk = slow

    return patch


def test_a_worker_killed_mid_chunk_loses_only_that_chunk(
    spec, client, local, tmp_path, monkeypatch
):
    table, local_out = local
    pids = client.run(os.getpid)  # worker address -> pid
    client.run(_slow_chunks(1.0))
    killed = {}
    write_part = Store.write_part

    def write_then_kill(self, i, df):
        write_part(self, i, df)
        if not killed:  # after the first part arrives: SIGKILL a worker holding a task
            busy = {w: keys for w, keys in client.processing().items() if keys}
            addr = next(iter(busy))
            killed.update(addr=addr, keys=list(busy[addr]), parts=len(_parts(self.out)))
            os.kill(pids[addr], signal.SIGKILL)

    monkeypatch.setattr(Store, "write_part", write_then_kill)
    out = str(tmp_path / "killed")
    try:
        got = run_sweep(spec, out=out, progress=False, report=False, client=client, executor="dask")
    finally:
        client.run(_slow_chunks(None))
    assert killed["keys"] and killed["parts"] == 1, killed
    assert pids[killed["addr"]] not in client.run(os.getpid).values()  # that process is gone
    _same(got, table)
    assert _files(out) == _files(local_out)  # no stray file: the killed worker wrote none


def test_resume_across_executors_equals_an_uninterrupted_run(spec, client, local, tmp_path):
    table, _ = local
    there = str(tmp_path / "local_then_dask")
    assert run_sweep(spec, out=there, progress=False, report=False, stop_after=2) is None
    assert len(_parts(there)) == 2
    resumed = run_sweep(
        spec, out=there, resume=True, progress=False, report=False, executor="dask", client=client
    )
    _same(resumed, table)

    back = str(tmp_path / "dask_then_local")
    stopped = run_sweep(
        spec, out=back, progress=False, report=False, stop_after=2, executor="dask", client=client
    )
    assert stopped is None and len(_parts(back)) == 2  # only the client writes parts
    _same(run_sweep(spec, out=back, resume=True, progress=False, report=False), table)


@pytest.mark.parametrize(
    "flags,message",
    [
        (["--executor", "foo"], "--executor: unknown executor 'foo'; allowed: local, dask"),
        (
            ["--executor", "dask", "--workers", "0"],
            "--workers: value 0 is out of range; allowed: >= 1",
        ),
        (["--workers", "2"], "--workers: only with --executor dask"),
        (["--scheduler", "tcp://h:8786"], "--scheduler: only with --executor dask"),
        (
            ["--executor", "dask", "--workers", "2", "--scheduler", "tcp://h:8786"],
            "not --workers and --scheduler",
        ),
        (["--executor", "dask", "--devices", "2"], "--devices: not with --executor dask"),
    ],
)
def test_bad_executor_flags_are_refused_before_anything_runs(tmp_path, capsys, flags, message):
    out = tmp_path / "out"
    assert main(["sweep", "sweeps/quick.toml", "--out", str(out), *flags]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize(
    "command", [["compare", "sweeps/compare_controllers.toml"], ["report", "realism"]]
)
def test_studies_built_from_sweeps_check_the_same_flags(tmp_path, capsys, command):
    out = tmp_path / "out"
    assert main([*command, "--out", str(out), "--executor", "dask", "--workers", "0"]) == 2
    assert "--workers: value 0 is out of range" in capsys.readouterr().err
    assert not out.exists()


def test_the_python_api_names_its_keywords(spec, tmp_path):
    with pytest.raises(ConfigError, match=r"^workers: only with executor dask"):
        run_sweep(spec, out=str(tmp_path / "o"), workers=2)
    with pytest.raises(
        ConfigError, match=r"^executor: unknown executor 'ray'; allowed: local, dask"
    ):
        run_sweep(spec, out=str(tmp_path / "o"), executor="ray")
    assert not (tmp_path / "o").exists()


def test_dask_without_dask_installed_names_the_flag_and_the_extra(tmp_path, capsys, monkeypatch):
    import jaxquad.runs.executor as executor

    monkeypatch.setitem(sys.modules, "distributed", None)
    assert executor.dask_installed() is False
    out = tmp_path / "out"
    assert main(["sweep", "sweeps/quick.toml", "--out", str(out), "--executor", "dask"]) == 2
    err = capsys.readouterr().err
    assert "--executor: dask needs the packages dask and distributed" in err
    assert "pip install 'jaxquad[dask]'" in err
    assert not out.exists()


@pytest.fixture
def one_cluster(monkeypatch):
    """A stand-in for the cluster a study opens: counts the opens, yields a token client."""
    import contextlib

    import jaxquad.runs.dask_executor as dask_executor

    opened = []

    @contextlib.contextmanager
    def open_client(workers, scheduler):
        opened.append(workers)
        yield "the client"

    monkeypatch.setattr(dask_executor, "open_client", open_client)
    return opened


def test_the_realism_wind_study_opens_one_cluster_for_all_its_sweeps(monkeypatch, one_cluster):
    import jaxquad.runs.realism as realism
    from jaxquad.runs.executor import executor_options

    seen = []
    monkeypatch.setattr(realism, "configurations", lambda *args: ["a", "b", "c"])
    monkeypatch.setattr(
        realism, "_wind_run", lambda config, *args: seen.append(args[-1]) or pd.DataFrame()
    )
    realism.wind_runs("unused", options=executor_options("dask", workers=2))
    assert one_cluster == [2]
    assert [o.kwargs() for o in seen] == [
        {"executor": "dask", "workers": None, "scheduler": None, "client": "the client"}
    ] * 3


def test_a_comparison_flies_every_flight_on_one_cluster(monkeypatch, one_cluster):
    from types import SimpleNamespace

    import jaxquad.runs.compare as compare
    from jaxquad.runs.executor import executor_options

    seen = []
    monkeypatch.setattr(compare, "_tuned_gains", lambda spec, c, *args: f"{c}.toml")
    monkeypatch.setattr(
        compare,
        "_fly",
        lambda spec, f, gains, out, progress, flags: seen.append(flags) or pd.DataFrame(),
    )
    flights = [SimpleNamespace(controller=c, tuned=True) for c in ("smc", "pid")]
    spec = SimpleNamespace(controllers=["smc", "pid"], flights=flights)
    compare._tune_and_fly(spec, "unused", print, {"resume": True}, executor_options("dask"))
    assert one_cluster == [None]  # a local cluster of the default size, opened once
    assert [(f["resume"], f["executor"], f["client"]) for f in seen] == [
        (True, "dask", "the client")
    ] * 2
