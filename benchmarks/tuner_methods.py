"""The tuning methods side by side at one rollout budget (issue 31, item 2): which one is the
default of ``jaxquad tune``.

For each shipped spec named: every method of ``[tune] method`` given the same global budget
(``--rollouts``; the gradient methods then add their iterations), and TPE alone at that
budget, one seed each; printed per row: the best training objective (true law), the held-out
objective on the spec's held-out plants (true law), rollouts and wall time (compilation
included). One process, rows one after another, so that the machine's noise is shared.

    python benchmarks/tuner_methods.py                                  # both shipped specs
    python benchmarks/tuner_methods.py --specs tune_paper --rollouts 6400 --methods cmaes tpe-cmaes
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
    args = ap.parse_args()
    from jaxquad.cli.common import use_all_cores

    use_all_cores()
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


if __name__ == "__main__":
    main()
