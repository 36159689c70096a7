"""Cost of the tuning gradient against a forward rollout (issue 5, item 3).

For the objective of ``sweeps/tune_equivalent.toml`` (CVaR of weighted indices, smooth law)
over N plants and T = 10 s: median wall time of the forward objective and of
``jax.value_and_grad`` of it, with the scan checkpointed every ``b`` control samples (and
without checkpointing on a smaller N, for the memory comparison). Each configuration runs in
its own process so its peak RSS is its own.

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


def worker(mode: str, n: int, every: int, repeats: int = 3) -> dict:
    sys.path.insert(0, ROOT)
    import jax
    import jax.numpy as jnp

    from jaxquad.tuning import draw_plants, initial_log_gains, load_tune_spec, make_objective
    spec = load_tune_spec(os.path.join(ROOT, "sweeps", "tune_equivalent.toml"))
    settings = dataclasses.replace(spec.sweep.settings, smooth=True, checkpoint_every=every)
    f = make_objective(spec, settings)
    fn = jax.jit(f if mode == "forward" else jax.value_and_grad(f))
    plants = {k: jnp.asarray(v, jnp.float32) for k, v in draw_plants(spec, n, 0).items()}
    theta = jnp.asarray(initial_log_gains(spec), jnp.float32)
    eps = jnp.asarray(1e-4, jnp.float32)
    t0 = time.perf_counter()
    jax.block_until_ready(fn(theta, plants, eps))
    first = time.perf_counter() - t0
    walls = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(theta, plants, eps))
        walls.append(time.perf_counter() - t0)
    return {"mode": mode, "N": n, "checkpoint_every": every, "wall_s": statistics.median(walls),
            "compile_s": first - statistics.median(walls),
            "rss_peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def main():
    if len(sys.argv) > 1 and sys.argv[1] == "--worker":
        print(json.dumps(worker(sys.argv[2], int(sys.argv[3]), int(sys.argv[4]))))
        return
    configs = [("forward", 1000, 0), ("grad", 1000, 100), ("forward", 100, 0), ("grad", 100, 100),
               ("grad", 100, 0)]
    rows = []
    for mode, n, every in configs:
        out = subprocess.run([sys.executable, __file__, "--worker", mode, str(n), str(every)],
                             capture_output=True, text=True)
        row = json.loads(out.stdout.strip().splitlines()[-1]) if out.returncode == 0 else \
            {"mode": mode, "N": n, "checkpoint_every": every, "error": out.stderr.strip()[-200:]}
        print(json.dumps(row), flush=True)
        rows.append(row)
    fwd = {r["N"]: r["wall_s"] for r in rows if r["mode"] == "forward" and "wall_s" in r}
    lines = ["| N | what | checkpoint every | wall [s] | x forward | compile [s] | peak RSS [MB] |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        if "error" in r:
            lines.append(f"| {r['N']} | {r['mode']} | {r['checkpoint_every']} | {r['error']} | | | |")
            continue
        ratio = r["wall_s"] / fwd[r["N"]] if r["N"] in fwd else float("nan")
        lines.append(f"| {r['N']} | {r['mode']} | {r['checkpoint_every'] or '-'} | {r['wall_s']:.2f} | "
                     f"{ratio:.2f} | {r['compile_s']:.1f} | {r['rss_peak_mb']:.0f} |")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
