"""The persistent compilation cache (jaxquad._xla.cache): a second identical ``jaxquad
simulate`` loads every compiled program from disk, none is rejected by the CPU loader, and
``JAXQUAD_NO_CACHE=1`` leaves the cache directory untouched.

Each run is its own process (the cache and the XLA flag it needs are per process).
"""

import json
import os
import subprocess
import sys

import pytest

# counts jax's own cache events while the CLI runs, prints them as JSON on the last line
_RUN = """
import json, sys
from jax import monitoring
events = {}
monitoring.register_event_listener(lambda name, **kw: events.__setitem__(name, events.get(name, 0) + 1))
from jaxquad.cli import main
code = main(["simulate", "--T", "0.05", "--json"])
print(json.dumps({"code": code, "requests": events.get("/jax/compilation_cache/compile_requests_use_cache", 0),
                  "hits": events.get("/jax/compilation_cache/cache_hits", 0)}))
"""


def _simulate(env_extra: dict) -> tuple[dict, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAXQUAD_")}
    env.update(env_extra)
    done = subprocess.run(
        [sys.executable, "-c", _RUN], capture_output=True, text=True, env=env, timeout=300
    )
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1]), done.stderr


def test_second_simulate_loads_every_program_from_the_cache(tmp_path):
    cache = tmp_path / "xla"
    first, _ = _simulate({"JAXQUAD_CACHE_DIR": str(cache)})
    # exit 4: the 0.05 s flight ran to the end and (so short) did not converge
    assert first["code"] == 4 and first["requests"] > 0 and first["hits"] == 0
    written = sorted(os.listdir(cache))
    assert written and all(name.endswith("-cache") for name in written)

    second, stderr = _simulate({"JAXQUAD_CACHE_DIR": str(cache)})
    assert second["requests"] == first["requests"]
    assert second["hits"] == second["requests"]
    # the loader's rejection (jax-ml/jax#38445) would be logged here and recompile
    assert "cpu_aot_loader" not in stderr and "not supported on the host" not in stderr
    assert sorted(os.listdir(cache)) == written


def test_opt_out_writes_nothing(tmp_path):
    cache = tmp_path / "xla"
    result, _ = _simulate({"JAXQUAD_CACHE_DIR": str(cache), "JAXQUAD_NO_CACHE": "1"})
    assert result["code"] == 4 and result["hits"] == 0
    assert not cache.exists()


@pytest.mark.parametrize("value, off", [("1", True), ("yes", True), ("0", False), ("", False)])
def test_opt_out_values(monkeypatch, value, off):
    from jaxquad._xla.cache import cache_opted_out

    monkeypatch.setenv("JAXQUAD_NO_CACHE", value)
    assert cache_opted_out() is off


def test_default_directory_order(monkeypatch, tmp_path):
    from jaxquad._xla.cache import default_cache_dir

    monkeypatch.delenv("JAXQUAD_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert default_cache_dir() == str(tmp_path / "jaxquad" / "xla")
    monkeypatch.setenv("JAXQUAD_CACHE_DIR", str(tmp_path / "mine"))
    assert default_cache_dir() == str(tmp_path / "mine")
