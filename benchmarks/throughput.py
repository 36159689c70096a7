"""Throughput of the standard workload, side by side with numpy and numba baselines.

Standard workload (issue 5): law ``equivalent``, ``attitude`` reference, T = 10 s,
dt = dt_ctrl = 1 ms (10,000 steps); plant m and k1..k6 each scaled by an independent
U(0.7, 1.3) factor (seed 0), model nominal; indices accumulated online, no trajectory kept.
Figure of merit: variant-steps per second = N x steps / wall seconds, after compilation.

Every (implementation, N) runs in a fresh subprocess, so compile time and peak RSS are its
own. Usage::

    python benchmarks/throughput.py                       # the full table -> reports/benchmarks.md
    python benchmarks/throughput.py --sizes 1000,10000 --impl jax32,numba --out /tmp/b.md

Implementations: ``jax32``/``jax64`` (jaxquad, batch sharded over all local CPU devices, one
per core), ``jax32-1dev`` (one device, XLA's own threads), ``jax-naive``
(baseline_jax_naive.py: a straightforward jit + vmap + scan rollout with a stacked 12-vector
state, one device, float32), ``numba`` (prange over variants,
all cores), ``numpy`` (vectorised over the batch, Python loop over time; measured on a
shorter horizon, ``--numpy-T``, since its cost per step does not depend on T), and
``crazyflow`` (baseline_crazyflow.py: another JAX drone simulator's own 1 kHz RK4 step, worlds
sharded over all cores; not the same loop, a reference; runs in the interpreter given by
``--crazyflow-python``, by default ``.venv-crazyflow`` from ``make bench-crazyflow``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
KEYS = ["m", "k1", "k2", "k3", "k4", "k5", "k6"]


def factors(n: int, seed: int = 0):
    import numpy as np

    rng = np.random.default_rng(seed)
    return {k: rng.uniform(0.7, 1.3, n) for k in KEYS}


def standard_plant(n: int) -> dict:
    """The standard workload's N plants for the baselines: Table II with m and k1..k6 scaled
    by the factors of :func:`factors` ((N,) arrays; the other constants scalars)."""
    sys.path.insert(0, HERE)
    import baseline_numpy as bn

    f = factors(n)
    return {**bn.TABLE_II, **{k: bn.TABLE_II[k] * f[k] for k in KEYS}}


def standard_overrides(n: int, plant: dict | None = None) -> dict:
    """The same N variants as ``simulate_batch`` overrides (``plant``: the dict of
    :func:`standard_plant`, when already made)."""
    plant = standard_plant(n) if plant is None else plant
    return {f"plant.{k}": plant[k] for k in KEYS}


#: The realism workload (``jax32@<controller>#realism``): wind (mean, Dryden turbulence, a
#: gust) and the realistic sensor (a 5-sample delay line, noise, bias, quantisation) on top
#: of the standard plants, every value a per-variant leaf as in a sweep.
REALISM = {
    "wind.mean.x": 5.0,
    "wind.turbulence.w20": 8.0,
    "wind.gust.z.amp": 2.0,
    "wind.gust.z.start": 1.0,
    "sensor.latency": 5.0,
    "sensor.phi.bias": 1e-3,
    "sensor.z.quant": 1e-3,
    "noise.phi": 1e-4,
    "noise.theta": 1e-4,
    "noise.z": 1e-3,
}


#: The wind of the realism workload alone (``#wind``).
WIND = {k: v for k, v in REALISM.items() if k.startswith("wind.")}
#: The aerodynamics of the airspeed (``#aero``; ``#wind+aero``: in the realism workload's
#: wind): RotorPy's AscTec Hummingbird coefficients (hummingbird_params.py), per-variant
#: leaves like a sweep's, so every term is computed (k_flap = 0 included).
AERO = {
    "aero.c_Dx": 0.5e-2,
    "aero.c_Dy": 0.5e-2,
    "aero.c_Dz": 1e-2,
    "aero.k_d": 1.19e-4,
    "aero.k_z": 2.32e-4,
    "aero.k_flap": 0.0,
}
#: The extra workloads by the name after ``#`` (joined with ``+``: ``#wind+aero``).
EXTRAS = {"realism": REALISM, "wind": WIND, "aero": AERO}
#: Extras that change the settings, not the parameters: ``#hold`` flies the position hold
#: through the default outer loop (``Settings.outer``, the integral loop) instead of the
#: attitude reference.
SETTING_EXTRAS = {"hold": {"reference": "hold"}}


def workload_parser(doc: str):
    """The arguments of the scripts that time the standard workload against a variant of it
    (``controllers.py``, ``realism.py``): --n, --T, --repeats, --out."""
    p = argparse.ArgumentParser(description=doc.split("\n")[0])
    p.add_argument("--n", type=int, default=10_000)
    p.add_argument("--T", type=float, default=10.0)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--out", default=os.path.join(ROOT, "reports", "benchmarks.md"))
    return p


def rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def worker(impl: str, n: int, T: float, repeats: int) -> dict:
    """Run one configuration in this process; returns timings (called in a subprocess)."""
    sys.path.insert(0, HERE)
    import baseline_numpy as bn

    plant = standard_plant(n)
    steps = int(round(T / 1e-3))
    rss0 = rss_mb()
    name = impl
    impl, _, controller = impl.partition("@")  # jax32@smc: the workload under another law
    controller, _, extra = controller.partition("#")  # jax32@st-equivalent#wind+aero
    if impl.startswith("jax") and impl != "jax-naive":
        import jax

        if impl == "jax64":
            jax.config.update("jax_enable_x64", True)
        from jaxquad import Settings, simulate_batch
        from jaxquad.sweep.devices import batch_sharding

        settings = Settings(
            T=T, dt=1e-3, x64=impl == "jax64", controller=controller or "st-equivalent"
        )
        devices = 1 if impl.endswith("1dev") else None
        sharding, ndev = batch_sharding(devices)
        if ndev > 1 and n % ndev:
            sharding, ndev = None, 1
        ov = standard_overrides(n, plant)
        if extra:
            import dataclasses

            import numpy as np

            for part in extra.split("+"):
                if part in SETTING_EXTRAS:
                    settings = dataclasses.replace(settings, **SETTING_EXTRAS[part])
                    continue
                ov.update({k: np.full(n, v) for k, v in EXTRAS[part].items()})

        def run():
            jax.block_until_ready(simulate_batch(ov, settings=settings, sharding=sharding))
    elif impl == "jax-naive":
        import baseline_jax_naive as bj

        def run():
            bj.run(plant, T=T, dt=1e-3)

        ndev = 1
    elif impl == "crazyflow":
        import baseline_crazyflow as bc
        import jax

        sim, ndev = bc.make_sim(n)

        def run():
            jax.block_until_ready(bc.run(sim, steps))

        # its second call traces and compiles again (the data's sharding changes after the
        # first step), so it needs two warm-up calls
    elif impl == "numba":
        import baseline_numba as bb

        def run():
            bb.run(plant, T=T, dt=1e-3)

        ndev = None
    else:

        def run():
            bn.simulate(plant, T=T, dt=1e-3)

        ndev = None
    warmups = 2 if impl == "crazyflow" else 1
    t0 = time.perf_counter()
    for _ in range(warmups):
        run()  # compile (and a first run)
    first = time.perf_counter() - t0
    walls = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        run()
        walls.append(time.perf_counter() - t0)
    wall = statistics.median(walls)
    return {
        "impl": name,
        "N": n,
        "T": T,
        "steps": steps,
        "wall_s": wall,
        "walls": walls,
        "compile_s": max(first - warmups * wall, 0.0),
        "rate": n * steps / wall,
        "rss_start_mb": rss0,
        "rss_peak_mb": rss_mb(),
        "devices": ndev,
    }


def run_config(impl, n, T, repeats, timeout, python=sys.executable) -> dict:
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
    if (
        impl.startswith("jax") and not impl.endswith("1dev") and impl != "jax-naive"
    ) or impl == "crazyflow":
        env["XLA_FLAGS"] = (
            env.get("XLA_FLAGS", "") + f" --xla_force_host_platform_device_count={os.cpu_count()}"
        )
    if not os.path.exists(python):
        return {"impl": impl, "N": n, "error": f"{python} not found (make bench-crazyflow)"}
    cmd = [python, __file__, "--worker", impl, str(n), str(T), str(repeats)]
    try:
        out = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return {"impl": impl, "N": n, "error": f"timeout after {timeout} s"}
    if out.returncode:
        return {"impl": impl, "N": n, "error": out.stderr.strip().splitlines()[-1]}
    return json.loads(out.stdout.strip().splitlines()[-1])


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    import jax

    return (
        f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, "
        f"jax {jax.__version__}, backend {jax.default_backend()}"
    )


def render(results: list[dict], args) -> str:
    by = {(r["impl"], r["N"]): r for r in results}
    lines = [
        "# Throughput: the standard workload",
        "",
        f"Generated by `python benchmarks/throughput.py {' '.join(sys.argv[1:])}` on "
        f"{time.strftime('%Y-%m-%d')}; machine: {machine()}.",
        "",
        "Workload: law `equivalent`, `attitude` reference, dt = dt_ctrl = 1 ms, plant m and "
        "k1..k6 scaled by U(0.7, 1.3) (seed 0), model nominal, indices online, no "
        f"trajectory. Horizon T = {args.T:g} s (numpy: {args.numpy_T:g} s). Rate = "
        "variant-steps per second after compilation, median of "
        f"{args.repeats} runs; compile = first call minus a steady call; RSS = peak "
        "resident memory of the process (each configuration in its own process).",
        "",
        "| implementation | N | variant-steps/s | wall [s] | compile [s] | peak RSS [MB] |",
        "|---|---|---|---|---|---|",
    ]
    for r in results:
        if "error" in r:
            lines.append(f"| {r['impl']} | {r['N']} | {r['error']} | | | |")
            continue
        lines.append(
            f"| {r['impl']} | {r['N']} | {r['rate']:.3g} | {r['wall_s']:.3g} | "
            f"{r['compile_s']:.2f} | {r['rss_peak_mb']:.0f} |"
        )
    lines += [
        "",
        "## Ratios measured in this run",
        "",
        "| N | jax32 / numba | jax32 / numpy | jax32 / jax-naive | jax64 / numba | jax32 / jax32-1dev | jax32 / crazyflow (not the same loop) |",
        "|---|---|---|---|---|---|---|",
    ]
    for n in args.sizes:

        def rate(impl, n=n):
            r = by.get((impl, n))
            return r["rate"] if r and "rate" in r else None

        def ratio(a, b):
            ra, rb = rate(a), rate(b)
            return f"{ra / rb:.2f}" if ra and rb else "-"

        lines.append(
            f"| {n} | {ratio('jax32', 'numba')} | {ratio('jax32', 'numpy')} | "
            f"{ratio('jax32', 'jax-naive')} | {ratio('jax64', 'numba')} | "
            f"{ratio('jax32', 'jax32-1dev')} | {ratio('jax32', 'crazyflow')} |"
        )
    mem = [by.get(("jax32", n)) for n in (10_000, 100_000)]
    if all(m and "rss_peak_mb" in m for m in mem):
        per = (mem[1]["rss_peak_mb"] - mem[0]["rss_peak_mb"]) * 1024 * 1024 / 90_000
        lines += ["", f"Memory growth per variant (jax32, N = 1e4 -> 1e5): {per:.0f} bytes."]
    return "\n".join(lines) + "\n"


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--worker", nargs=4, help=argparse.SUPPRESS)
    p.add_argument("--sizes", default="1,100,1000,10000,100000")
    p.add_argument("--impl", default="jax32,jax64,jax32-1dev,jax-naive,numba,numpy,crazyflow")
    p.add_argument(
        "--crazyflow-python",
        default=os.path.join(ROOT, ".venv-crazyflow", "bin", "python"),
        help="interpreter with crazyflow installed (make bench-crazyflow)",
    )
    p.add_argument("--T", type=float, default=10.0)
    p.add_argument("--numpy-T", type=float, default=0.5)
    p.add_argument("--numpy-max", type=int, default=100_000)
    p.add_argument(
        "--large",
        type=int,
        default=100_000,
        help="from this N on, run only --impl-large (keeps the full table under ~20 min)",
    )
    p.add_argument("--impl-large", default="jax32,numba,numpy")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--timeout", type=float, default=1800)
    p.add_argument("--out", default=os.path.join(ROOT, "reports", "benchmarks.md"))
    p.add_argument("--json", default=None, help="also write raw results here")
    args = p.parse_args()
    if args.worker:
        impl, n, T, rep = args.worker
        print(json.dumps(worker(impl, int(n), float(T), int(rep))))
        return
    args.sizes = [int(float(s)) for s in args.sizes.split(",")]
    results = []
    for n in args.sizes:
        impls = args.impl.split(",")
        if n >= args.large:
            impls = [i for i in impls if i in args.impl_large.split(",")]
        for impl in impls:
            if impl == "numpy" and n > args.numpy_max:
                continue
            T = args.numpy_T if impl == "numpy" else args.T
            reps = 1 if n * T >= 1e6 else args.repeats
            python = args.crazyflow_python if impl == "crazyflow" else sys.executable
            r = run_config(impl, n, T, reps, args.timeout, python)
            results.append(r)
            print(json.dumps(r), flush=True)
    sys.path.insert(0, HERE)
    from sections import keep_sections  # startup.py's section stays as it is

    text = keep_sections(args.out, render(results, args))
    with open(args.out, "w") as fh:
        fh.write(text)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=1)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
