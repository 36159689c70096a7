"""Cost of the tuning gradient against a forward rollout (issue 5, item 3).

For the objective of ``sweeps/tune_equivalent.toml`` (CVaR of weighted indices, smooth law)
over N plants and T = 10 s: median wall time of the forward objective and of
``jax.value_and_grad`` of it, with the scan checkpointed every ``b`` control samples (and
without checkpointing on a smaller N, for the memory comparison), with the plants split over
all CPU devices (one per core, as ``jaxquad tune`` runs) and on one device. Each
configuration runs in its own process (its peak RSS is its own), which times the forward
and the gradient alternately, so that the machine's noise hits both alike.

    python benchmarks/gradient_cost.py                  # N = 1000, b = 100; N = 100 unchunked
"""

from __future__ import annotations

import dataclasses
import json
import os
import resource
import statistics
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def objective_pair(n: int, every: int, devices: int | None = None, T: float | None = None):
    """(forward, value_and_grad, args): the tuner's objective for ``sweeps/tune_equivalent.toml``
    (smooth law, float32) over n plants split over ``devices`` (None: all), compiled as the
    tuner compiles it; the forward with an unchunked scan, the gradient checkpointed every
    ``every`` samples (0: not at all); ``T`` [s] replaces the spec's horizon."""
    sys.path.insert(0, ROOT)
    import jax
    import jax.numpy as jnp

    from jaxquad._xla import compiler
    from jaxquad.spec.tune import load_tune_spec
    from jaxquad.tuning.objective import draw_plants, initial_log_gains, make_objective

    spec = load_tune_spec(os.path.join(ROOT, "sweeps", "tune_equivalent.toml"))
    smooth = dataclasses.replace(spec.sweep.settings, smooth=True, checkpoint_every=0)
    if T is not None:
        smooth = dataclasses.replace(smooth, T=T)
    forward = compiler.jit(make_objective(spec, smooth, devices=devices))
    grad = compiler.jit(
        jax.value_and_grad(
            make_objective(
                spec, dataclasses.replace(smooth, checkpoint_every=every), devices=devices
            )
        )
    )
    plants = {k: jnp.asarray(v, jnp.float32) for k, v in draw_plants(spec, n, 0).items()}
    args = (
        jnp.asarray(initial_log_gains(spec), jnp.float32),
        plants,
        jnp.asarray(1e-4, jnp.float32),
    )
    return forward, grad, args


def time_alternately(fns: dict, args, repeats: int) -> tuple[dict, dict]:
    """({name: first-call seconds}, {name: [steady-call seconds]}): each function called once,
    then all of them in turn ``repeats`` times, so that the machine's noise hits them alike."""
    import jax

    first = {}
    for name, fn in fns.items():
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        first[name] = time.perf_counter() - t0
    walls = {name: [] for name in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            jax.block_until_ready(fn(*args))
            walls[name].append(time.perf_counter() - t0)
    return first, walls


def worker(n: int, every: int, devices: int, repeats: int = 5) -> dict:
    """Forward and value_and_grad of the same objective, compiled as the tuner compiles them,
    timed alternately in this process (so machine noise hits both alike)."""
    import jax

    forward, grad, args = objective_pair(n, every, devices or None)
    first, walls = time_alternately({"forward": forward, "grad": grad}, args, repeats)
    med = {k: statistics.median(v) for k, v in walls.items()}
    return {
        "N": n,
        "checkpoint_every": every,
        "devices": devices or len(jax.local_devices()),
        "forward_s": med["forward"],
        "grad_s": med["grad"],
        "ratio": med["grad"] / med["forward"],
        "forward_compile_s": first["forward"] - med["forward"],
        "grad_compile_s": first["grad"] - med["grad"],
        "walls": walls,
        "rss_peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }


def main():
    if len(sys.argv) > 1 and sys.argv[1] == "--worker":
        print(json.dumps(worker(int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]))))
        return
    # (N, checkpoint every (0: none), devices (0: all))
    configs = [(1000, 100, 0), (1000, 100, 1), (100, 100, 1), (100, 0, 1)]
    env = dict(
        os.environ,
        XLA_FLAGS=os.environ.get("XLA_FLAGS", "")
        + f" --xla_force_host_platform_device_count={os.cpu_count()}",
    )
    rows = []
    for n, every, devices in configs:
        out = subprocess.run(
            [sys.executable, __file__, "--worker", str(n), str(every), str(devices)],
            capture_output=True,
            text=True,
            env=env,
        )
        row = (
            json.loads(out.stdout.strip().splitlines()[-1])
            if out.returncode == 0
            else {
                "N": n,
                "checkpoint_every": every,
                "devices": devices,
                "error": out.stderr.strip()[-200:],
            }
        )
        print(json.dumps(row), flush=True)
        rows.append(row)
    lines = [
        "| N | devices | checkpoint every | forward [s] | value_and_grad [s] | x forward | "
        "compile fwd / grad [s] | peak RSS [MB] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        if "error" in r:
            lines.append(
                f"| {r['N']} | {r['devices']} | {r['checkpoint_every']} | {r['error']} | | | | |"
            )
            continue
        lines.append(
            f"| {r['N']} | {r['devices']} | {r['checkpoint_every'] or '-'} | {r['forward_s']:.2f} | "
            f"{r['grad_s']:.2f} | {r['ratio']:.2f} | {r['forward_compile_s']:.1f} / "
            f"{r['grad_compile_s']:.1f} | {r['rss_peak_mb']:.0f} |"
        )
    text = [
        "# Cost of the tuning gradient",
        "",
        "Generated by `python benchmarks/gradient_cost.py`: the objective of "
        "`sweeps/tune_equivalent.toml` (smooth law, float32, T = 10 s), the forward "
        "(unchunked scan) against `jax.value_and_grad` with the scan checkpointed every "
        "100 control samples (or not at all), both with the tuner's compiler options "
        f"(`compiler.jit`); plants split over all {os.cpu_count()} CPU devices (shard_map) "
        f"or on one of them (devices = 1: the process still has {os.cpu_count()}). "
        "Each configuration runs in its own process, which times the forward and the "
        "gradient alternately (medians of 5); peak RSS is that process's (the gradient's "
        "dominates).",
        "",
    ] + lines
    out = os.path.join(ROOT, "reports", "benchmarks_gradient.md")
    with open(out, "w") as fh:
        fh.write("\n".join(text) + "\n")
    print("\n".join(lines))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
