"""The tuning methods side by side at one rollout budget (issue 31, item 2): which one is the
default of ``jaxquad tune``.

For each shipped spec named: every method of ``[tune] method`` given the same global budget
(``--rollouts``; the gradient methods then add their iterations), and TPE alone at that
budget, one seed each; printed per row: the best training objective (true law), the held-out
objective on the spec's held-out plants (true law), rollouts and wall time (compilation
included). One process, rows one after another, so that the machine's noise is shared.

    python benchmarks/tuner_methods.py                                  # both shipped specs
    python benchmarks/tuner_methods.py --specs tune_paper --rollouts 6400 --methods cmaes tpe-cmaes

``--equal-wall K``: instead, for K seeds of the searches, the first of ``--methods``
(a derivative-free method) with ``--rollouts`` against CMA-ES given the same wall time (the
held-out comparison's "equal wall time" row), and the ratio of their held-out objectives
(< 1: the method is better), with its geometric mean over specs and seeds::

    python benchmarks/tuner_methods.py --equal-wall 3 --rollouts 6400 --methods sep-cmaes \
        --specs tune_equivalent tune_paper tune_hold_wind tune_smc_sat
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
    args = ap.parse_args()
    from jaxquad.cli.common import use_all_cores

    use_all_cores()
    if args.equal_wall:
        return equal_wall(args.specs, args.rollouts, args.equal_wall, args.methods[0])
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


def equal_wall(specs: list, rollouts: int, seeds: int, method: str) -> None:
    """The ``--equal-wall`` rows (module docstring)."""
    import math

    import numpy as np

    from jaxquad.spec.tune import load_tune_spec
    from jaxquad.spec.tune_options import Method
    from jaxquad.tuning import methods
    from jaxquad.tuning.baselines import cmaes_search
    from jaxquad.tuning.loop import tune
    from jaxquad.tuning.objective import draw_plants, evaluate

    print(
        f"{'spec':16s} {'seed':>4s} {method:>10s} {'wall [s]':>8s} {'CMA-ES':>10s} "
        f"{'rollouts':>8s} {'ratio':>6s}"
    )
    ratios = []
    for name in specs:
        spec0 = load_tune_spec(os.path.join(ROOT, "sweeps", f"{name}.toml"))
        options = dataclasses.replace(
            spec0.options, method=Method(method), global_rollouts=rollouts
        )
        spec = dataclasses.replace(spec0, options=options)
        train = draw_plants(spec, spec.sweep.samples, spec.sweep.seed)
        held = draw_plants(spec, spec.heldout_samples, spec.heldout_seed)
        for k in range(seeds):
            methods.TPE_CMAES_SEEDS = (16 + 100 * k, 17 + 100 * k)
            methods.CMAES_SEED = 10 + 100 * k
            r = tune(spec, progress=None)
            cma = cmaes_search(
                spec,
                100 * rollouts,
                train,
                seed=spec.sweep.seed + 14 + 100 * k,
                wall_budget=r.wall_s,
            )
            a, b = evaluate(spec, np.stack([r.gains, cma.gains]), held)
            ratios.append(a / b)
            print(
                f"{name:16s} {k:4d} {a:10.5g} {r.wall_s:8.1f} {b:10.5g} {cma.rollouts:8d} "
                f"{a / b:6.3f}",
                flush=True,
            )
    print(
        f"geometric mean of the ratios: {math.exp(np.mean(np.log(ratios))):.3f} "
        f"({len(ratios)} pairs; < 1: {method} better at equal wall time); {method} better "
        f"in {sum(r < 1 for r in ratios)} of {len(ratios)}"
    )


if __name__ == "__main__":
    main()
