"""Where the tuner's wall time goes, and which gradient is cheaper (issue 31, item 2).

For ``sweeps/tune_equivalent.toml`` (12 gains, T = 10 s, float32, the plants split over all
CPU devices as ``jaxquad tune`` runs), in one process so that the machine's noise hits every
row alike: the compilation time and the median wall time of one call of

* the multi-start gradient (:mod:`jaxquad.tuning.multistart`) of K starts x P plants, by
  reverse mode (the checkpointed scan) and by forward-mode sensitivities (12 tangents);
* the true-law judgement of the K starts on the P training plants;
* one CMA-ES population (11 candidates x P plants, true law: what a baseline pays per
  generation);

and the cost per start and iteration, so that K can be chosen where a start is cheapest.

    python benchmarks/tuner_cost.py                    # K = 1, 4, 8; P = 16
    python benchmarks/tuner_cost.py --starts 1 8 --plants 16 32 --T 2
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)


def _timed(f, *args, repeats: int = 3):
    """(first call [s], median of the next ``repeats`` [s]) of ``f(*args)``, blocking."""
    import jax

    t0 = time.perf_counter()
    jax.block_until_ready(f(*args))
    first = time.perf_counter() - t0
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(f(*args))
        runs.append(time.perf_counter() - t0)
    return first, statistics.median(runs)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--starts", type=int, nargs="+", default=[1, 4, 8])
    ap.add_argument("--plants", type=int, nargs="+", default=[16])
    ap.add_argument("--T", type=float, default=None, help="horizon [s] (default: the spec's)")
    ap.add_argument("--modes", nargs="+", default=["reverse", "forward"])
    args = ap.parse_args()
    from jaxquad.cli.common import use_all_cores

    use_all_cores()  # one CPU device per core, as `jaxquad tune` runs
    import jax
    import jax.numpy as jnp
    import numpy as np

    from jaxquad._xla.precision import float64
    from jaxquad.spec.tune import load_tune_spec
    from jaxquad.tuning.baselines import population_size
    from jaxquad.tuning.multistart import compiled_starts
    from jaxquad.tuning.objective import draw_plants, evaluate, initial_log_gains

    spec = load_tune_spec(os.path.join(ROOT, "sweeps", "tune_equivalent.toml"))
    if args.T is not None:
        sweep = dataclasses.replace(
            spec.sweep, settings=dataclasses.replace(spec.sweep.settings, T=args.T)
        )
        spec = dataclasses.replace(spec, sweep=sweep)
    s = spec.settings
    smooth = dataclasses.replace(s, smooth=True)
    true = dataclasses.replace(s, smooth=False)
    g0 = initial_log_gains(spec)
    G = len(g0)
    print(
        f"tune_equivalent: G = {G} gains, T = {s.T:g} s, dt = {s.dt:g} s, "
        f"{jax.device_count()} devices, checkpoint_every = {s.checkpoint_every}"
    )
    print(
        f"{'what':34s} {'K':>3s} {'P':>3s} {'compile [s]':>11s} {'call [s]':>9s} "
        f"{'per start [s]':>13s}"
    )
    with float64(s.x64):
        for P in args.plants:
            plants = {k: jnp.asarray(v, jnp.float32) for k, v in draw_plants(spec, P, 0).items()}
            eps = jnp.asarray(1e-4, jnp.float32)
            for K in args.starts:
                rng = np.random.default_rng(K)
                theta = jnp.asarray(g0 + rng.uniform(-0.3, 0.3, (K, G)), jnp.float32)
                for mode in args.modes:
                    vg, per = compiled_starts(spec, smooth, true, None, mode)
                    first, call = _timed(vg, theta, plants, eps)
                    print(
                        f"{'gradient, ' + mode:34s} {K:3d} {P:3d} {first - call:11.2f} "
                        f"{call:9.3f} {call / K:13.3f}",
                        flush=True,
                    )
                first, call = _timed(per, theta, plants, eps)
                print(
                    f"{'true-law judgement':34s} {K:3d} {P:3d} {first - call:11.2f} "
                    f"{call:9.3f} {call / K:13.3f}",
                    flush=True,
                )
            lam = population_size(G)
            sets = np.exp(g0 + np.random.default_rng(0).uniform(-1, 1, (lam, G)))
            train = {k: np.asarray(v) for k, v in plants.items()}
            first, call = _timed(evaluate, spec, sets, train)
            print(
                f"{'CMA-ES population (true law)':34s} {lam:3d} {P:3d} {first - call:11.2f} "
                f"{call:9.3f} {call / lam:13.3f}",
                flush=True,
            )


if __name__ == "__main__":
    main()
