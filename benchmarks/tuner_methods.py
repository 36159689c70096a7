"""The tuning methods side by side at one rollout budget (issue 31, item 2): which one is the
default of ``jaxquad tune``.

For each shipped spec named: every method of ``[tune] method`` given the same global budget
(``--rollouts``; the gradient methods then add their iterations), and TPE alone at that
budget, one seed each; printed per row: the best training objective (true law), the held-out
objective on the spec's held-out plants (true law), rollouts and wall time (compilation
included). One process, rows one after another, so that the machine's noise is shared.

    python benchmarks/tuner_methods.py                                  # both shipped specs
    python benchmarks/tuner_methods.py --specs tune_paper --rollouts 6400 --methods cmaes tpe-cmaes

``--equal-wall K``: instead, for K seeds of the searches, the first of ``--methods`` (a
derivative-free method with ``--rollouts``, or a gradient method with the spec's
``steps``) against ``--against`` (CMA-ES, or sep-CMA-ES) given the same wall time (the
held-out comparison's "equal wall time" row), both choosing on the validation plants, and
the ratio of their held-out objectives (< 1: the method is better) with its paired 95 %
interval over the held-out plants, and the ratios' geometric mean over specs and seeds.
Every run starts cold (``jax.clear_caches()``): each pays its own compilation.
``--specs`` takes shipped names or paths (``benchmarks/specs/`` holds two specs of its
own). A single-start gradient on fixed plants draws nothing at random: it runs once and
its wall time is given to each seed of the rival::

    python benchmarks/tuner_methods.py --equal-wall 3 --rollouts 6400 --methods sep-cmaes \
        --specs tune_equivalent tune_paper tune_hold_wind tune_smc_sat
    python benchmarks/tuner_methods.py --equal-wall 3 --methods gradient --against sep-cmaes \
        --specs tune_equivalent tune_paper tune_hold_wind tune_smc_sat \
        benchmarks/specs/tune_step_lag.toml benchmarks/specs/tune_pid_attitude.toml
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--specs", nargs="+", default=["tune_equivalent", "tune_paper"])
    ap.add_argument("--rollouts", type=int, default=12_800)
    ap.add_argument("--methods", nargs="+", default=["cmaes", "tpe-cmaes", "cmaes-gradient", "tpe"])
    ap.add_argument("--steps", type=int, default=10, help="gradient iterations (polish)")
    ap.add_argument("--equal-wall", type=int, default=0, metavar="K")
    ap.add_argument(
        "--against", choices=["cmaes", "sep-cmaes"], default="cmaes", help="--equal-wall's rival"
    )
    args = ap.parse_args()
    from jaxquad.cli.common import use_all_cores

    use_all_cores()
    if args.equal_wall:
        return equal_wall(args.specs, args.rollouts, args.equal_wall, args.methods[0], args.against)
    import numpy as np

    from jaxquad.spec.tune import load_tune_spec
    from jaxquad.spec.tune_options import Method
    from jaxquad.tuning.baselines import tpe_search
    from jaxquad.tuning.loop import tune
    from jaxquad.tuning.objective import draw_plants, evaluate

    print(
        f"{'spec':16s} {'method':15s} {'training':>9s} {'held-out':>9s} {'rollouts':>8s} "
        f"{'wall [s]':>8s}"
    )
    for name in args.specs:
        spec0 = load_tune_spec(os.path.join(ROOT, "sweeps", f"{name}.toml"))
        train = draw_plants(spec0, spec0.sweep.samples, spec0.sweep.seed)
        held = draw_plants(spec0, spec0.heldout_samples, spec0.heldout_seed)
        for method in args.methods:
            t0 = time.time()
            if method == "tpe":  # the baseline alone, as a reference row
                found = tpe_search(spec0, args.rollouts, train, seed=spec0.sweep.seed + 16)
                gains, rollouts, wall = found.gains, found.rollouts, time.time() - t0
                spec = spec0
            else:
                options = dataclasses.replace(
                    spec0.options,
                    method=Method(method),
                    global_rollouts=args.rollouts,
                    steps=args.steps,
                    backtrack=False,
                    adversary=None,
                )
                spec = dataclasses.replace(spec0, options=options)
                r = tune(spec, progress=None)
                gains, rollouts, wall = r.gains, r.rollouts, r.wall_s
            both = (
                evaluate(spec, np.asarray(gains)[None], train)[0],
                evaluate(spec, np.asarray(gains)[None], held)[0],
            )
            print(
                f"{name:16s} {method:15s} {both[0]:9.5g} {both[1]:9.5g} {rollouts:8d} {wall:8.1f}",
                flush=True,
            )


def _spec_path(name: str) -> str:
    """A shipped spec's name (``sweeps/<name>.toml``) or a path to a spec file."""
    return name if name.endswith(".toml") else os.path.join(ROOT, "sweeps", f"{name}.toml")


def _deterministic(spec) -> bool:
    """Whether ``spec``'s search draws nothing from its seed: a single-start gradient
    without random start candidates or an adversary (its resampled training batches
    come from the spec's seed), whose every seed is the same run."""
    o = spec.options
    return o.method.value == "gradient" and not o.init_candidates and o.adversary is None


def _cold() -> None:
    """Forget every compiled program, so that each run below pays its own compilation,
    as a user's first run does."""
    import jax

    jax.clear_caches()


def equal_wall(specs: list, rollouts: int, seeds: int, method: str, against: str) -> None:
    """The ``--equal-wall`` rows (module docstring): ``method`` as the spec sets it up
    (its ``steps``, or ``rollouts`` for a derivative-free one), then ``against`` (``cmaes``
    or ``sep-cmaes``) given the same wall time, both choosing on the validation plants; the
    ratio of their held-out objectives with its paired 95 % interval over the held-out
    plants."""
    import math

    import numpy as np

    from jaxquad.spec.tune import load_tune_spec
    from jaxquad.spec.tune_options import Method
    from jaxquad.tuning import methods
    from jaxquad.tuning.baselines import cmaes_search
    from jaxquad.tuning.loop import tune
    from jaxquad.tuning.objective import draw_plants, evaluate_per_plant, initial_log_gains
    from jaxquad.tuning.pairs import against_tuned, statistic
    from jaxquad.tuning.validation import Validation

    print(
        f"{'spec':18s} {'seed':>4s} {method:>12s} {'wall [s]':>8s} {'1st it [s]':>10s} "
        f"{against:>10s} {'rollouts':>8s} {'ratio':>6s} {'95 % interval':>15s} verdict",
        flush=True,
    )
    ratios = []
    for name in specs:
        spec0 = load_tune_spec(_spec_path(name))
        options = dataclasses.replace(
            spec0.options, method=Method(method), global_rollouts=rollouts
        )
        spec = dataclasses.replace(spec0, options=options)
        train = draw_plants(spec, spec.sweep.samples, spec.sweep.seed)
        held = draw_plants(spec, spec.heldout_samples, spec.heldout_seed)
        f, _ = statistic(spec)
        r = None
        for k in range(seeds):
            methods.TPE_CMAES_SEEDS = (16 + 100 * k, 17 + 100 * k)
            methods.CMAES_SEED = 10 + 100 * k
            if r is None or not _deterministic(spec):
                _cold()
                r = tune(spec, progress=None, seed_shift=1000 * k)
                first = float(r.marks[0][1]) if r.marks else math.nan
            _cold()
            cma = cmaes_search(
                spec,
                100 * max(rollouts, r.rollouts),
                train,
                seed=spec.sweep.seed + 14 + 100 * k,
                wall_budget=r.wall_s,
                separable=against == "sep-cmaes",
                validation=Validation(spec),
            )
            per = evaluate_per_plant(
                spec, np.stack([np.exp(initial_log_gains(spec)), r.gains, cma.gains]), held
            )
            pair = against_tuned(spec, ["initial", method, against], per)[1]
            start, a, b = (float(f(np.asarray(row, float))) for row in per)
            ratios.append(a / b)
            lo, hi = pair.ci95
            print(
                f"{name[-18:]:18s} {k:4d} {a:12.5g} {r.wall_s:8.1f} {first:10.1f} {b:10.5g} "
                f"{cma.rollouts:8d} {a / b:6.3f} [{lo:6.3f}, {hi:6.3f}] {pair.verdict}; "
                f"start {start:.5g} ({a / start:.1%} of it), {len(r.history)} iterations",
                flush=True,
            )
    print(
        f"geometric mean of the ratios: {math.exp(np.mean(np.log(ratios))):.3f} "
        f"({len(ratios)} pairs; < 1: {method} better at equal wall time); {method} better "
        f"in {sum(r < 1 for r in ratios)} of {len(ratios)}"
    )


if __name__ == "__main__":
    main()
