"""Where the gradient method's first iteration goes (issue 41, item 3: the first iteration
within 15 s on the shipped specs on this machine).

For each shipped tuning spec named, in a fresh process each (the programs jaxquad keeps in
a process would otherwise make every spec after the first warm), ``tune`` with ``[tune]
method = "gradient"`` and ``steps`` iterations (default 2), no baselines, no held-out
flight; printed per spec: the first and later iterations' wall times (the result's
``marks``, the multi-start's candidates and compilation included) and, for every program
jax compiled before the first iteration ended, its trace, lowering and XLA compile times
(jax's own compile events, :mod:`jax.monitoring`), so that what dominates is named. The
persistent compilation cache is off (``JAXQUAD_NO_CACHE=1``): a cold start is measured.

    python benchmarks/gradient_compile.py
    python benchmarks/gradient_compile.py --specs tune_paper --steps 3
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SHIPPED = ["tune_equivalent", "tune_paper", "tune_smc_sat", "tune_hold_wind", "tune_minmax"]
EVENTS = {
    "/jax/core/compile/jaxpr_trace_duration": "trace",
    "/jax/core/compile/jaxpr_to_mlir_module_duration": "lower",
    "/jax/core/compile/backend_compile_duration": "compile",
}


def one(name: str, steps: int) -> dict:
    """The first iterations of ``name`` in this process: wall times and compile events."""
    sys.path.insert(0, ROOT)
    import dataclasses

    from jax import monitoring

    from jaxquad.spec.tune import load_tune_spec
    from jaxquad.spec.tune_options import Method
    from jaxquad.tuning.loop import tune

    events = []
    t0 = time.time()

    def listen(event, duration, fun_name="?", **_):
        if event in EVENTS:
            events.append((time.time() - t0, EVENTS[event], str(fun_name), duration))

    monitoring.register_event_duration_secs_listener(listen)
    spec = load_tune_spec(os.path.join(ROOT, "sweeps", f"{name}.toml"))
    options = dataclasses.replace(spec.options, method=Method("gradient"), steps=steps)
    spec = dataclasses.replace(spec, options=options)
    t0 = time.time()
    r = tune(spec, progress=None)
    walls = [float(wall) for _, wall in r.marks]
    return {"spec": name, "walls": walls, "events": events}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--specs", nargs="+", default=SHIPPED)
    ap.add_argument("--steps", type=int, default=2)
    ap.add_argument("--one", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one:
        print(json.dumps(one(args.one, args.steps)))
        return
    env = dict(os.environ, JAXQUAD_NO_CACHE="1")
    for name in args.specs:
        out = subprocess.run(
            [sys.executable, __file__, "--one", name, "--steps", str(args.steps)],
            env=env,
            capture_output=True,
            text=True,
            check=True,
        )
        r = json.loads(out.stdout.strip().splitlines()[-1])
        walls = r["walls"]
        first = walls[0]
        later = [b - a for a, b in zip(walls, walls[1:])]
        print(
            f"{name}: first iteration {first:.1f} s, later "
            + ", ".join(f"{w:.2f}" for w in later)
            + " s"
        )
        per = {}
        for at, kind, fun, dur in r["events"]:
            if at <= first + 0.5:
                d = per.setdefault(fun, {"trace": 0.0, "lower": 0.0, "compile": 0.0})
                d[kind] += dur
        rows = sorted(per.items(), key=lambda kv: -sum(kv[1].values()))
        total = {k: sum(d[k] for _, d in rows) for k in ("trace", "lower", "compile")}
        print(f"  {'program':40s} {'trace':>7s} {'lower':>7s} {'compile':>8s}")
        for fun, d in rows[:8]:
            print(f"  {fun[:40]:40s} {d['trace']:7.2f} {d['lower']:7.2f} {d['compile']:8.2f}")
        print(
            f"  {'all ' + str(len(rows)) + ' programs':40s} {total['trace']:7.2f} "
            f"{total['lower']:7.2f} {total['compile']:8.2f}",
            flush=True,
        )


if __name__ == "__main__":
    main()
