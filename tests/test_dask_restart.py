"""A Dask run whose worker is replaced mid-run (issue 42): the summary's device count is the
number of distinct workers that returned parts, not the cluster's workers at the end, and the
table is the in-process run's.

The cluster runs in this process (``processes=False``): its workers share the compiled study
of the in-process run, so the test stays short. It starts with one worker; when that worker's
first part arrives, a new worker joins (a new address) and the first is closed, as a restart
leaves it. The count is checked against the scheduler's task stream (which worker finished
each of the run's tasks), a record kept apart from the executor's."""

import os
import re
import textwrap

import pytest
from test_sweep import SMALL, _same

from jaxquad.runs.sweep import run_sweep
from jaxquad.spec.sweep import load_spec
from jaxquad.store.parts import Store

distributed = pytest.importorskip("distributed")


def test_a_worker_replaced_mid_run_still_counts(tmp_path, monkeypatch):
    path = tmp_path / "small.toml"
    path.write_text(textwrap.dedent(SMALL))
    spec = load_spec(str(path))
    plain = run_sweep(spec, out=str(tmp_path / "local"), progress=False, report=False)

    with (
        distributed.LocalCluster(
            n_workers=1, threads_per_worker=1, processes=False, dashboard_address=":0"
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        client.wait_for_workers(1)
        (first,) = client.nthreads()
        replaced = []
        write_part = Store.write_part

        def write_then_replace(self, i, df):
            write_part(self, i, df)
            if not replaced:  # the first part is the lone first worker's
                cluster.scale(2)
                client.wait_for_workers(2)
                (worker,) = [w for w in cluster.workers.values() if w.address == first]
                cluster.sync(worker.close)
                replaced.append(first)

        monkeypatch.setattr(Store, "write_part", write_then_replace)
        with distributed.get_task_stream(client) as stream:
            got = run_sweep(
                spec, out=str(tmp_path / "dask"), progress=False, executor="dask", client=client
            )
        after = set(client.nthreads())

    # the run's tasks are its parts' (the key names the part); restarts may repeat one
    returned = {t["worker"] for t in stream.data if "-part-" in str(t["key"])}
    assert replaced == [first] and first in returned and first not in after
    assert len(returned) == 2 and after < returned  # the case: one worker at the end
    _same(got, plain)
    summary = open(os.path.join(tmp_path, "dask", "summary.md")).read()
    line = re.search(r"^\* chunk .*$", summary, re.M).group(0)
    assert f"devices {len(returned)} (Dask workers that returned parts" in line, line


def test_the_device_line_counts_what_this_run_computed():
    from jaxquad.reports.sweep import _devices_text

    assert _devices_text(3, False) == "devices 3"
    assert _devices_text(2, True).startswith("devices 2 (Dask workers that returned parts")
    # a resume that reused every part computed nothing here: no device is claimed
    assert _devices_text(0, True) == "devices: none in this run (Dask: every part was reused)"
