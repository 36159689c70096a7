"""Which law the gradient method should fly forward (issue 41, item 3): the smooth
surrogate annealed to its ``eps_end``, or straight-through (the true law forward, the
surrogate's derivatives backward), so that what the optimiser lowers is what is judged.

For each spec named (shipped names or paths), ``--method gradient`` with the spec's
settings, once with ``gradient = "smooth"`` and once ``"straight-through"``, nothing else
changed. Printed per run: the last iteration's training objective under the law flown
forward (``objective``) and under the true law (``true_objective``) and their gap, the
held-out objective of the chosen gains (true law) and its share of the initial gains', and
the pair straight-through / smooth over the held-out plants (ratio, 95 % interval,
verdict). One process, runs one after another.

    python benchmarks/gradient_surrogate.py
    python benchmarks/gradient_surrogate.py --specs tune_equivalent --steps 20
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
DEFAULT_SPECS = ["tune_equivalent", "tune_smc_sat", "tune_hold_wind", "tune_paper"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--specs", nargs="+", default=DEFAULT_SPECS)
    ap.add_argument("--steps", type=int, default=None, help="iterations (default: the spec's)")
    args = ap.parse_args()
    from jaxquad.cli.common import use_all_cores

    use_all_cores()
    import numpy as np

    from jaxquad.spec.tune import load_tune_spec
    from jaxquad.spec.tune_options import Gradient, Method
    from jaxquad.tuning.loop import tune
    from jaxquad.tuning.objective import draw_plants, evaluate_per_plant, initial_log_gains
    from jaxquad.tuning.pairs import against_tuned, statistic

    print(
        f"{'spec':18s} {'forward':17s} {'objective':>10s} {'true':>10s} {'gap':>7s} "
        f"{'held-out':>10s} {'of start':>8s} {'wall [s]':>8s}",
        flush=True,
    )
    for name in args.specs:
        path = name if name.endswith(".toml") else os.path.join(ROOT, "sweeps", f"{name}.toml")
        spec0 = load_tune_spec(path)
        held = draw_plants(spec0, spec0.heldout_samples, spec0.heldout_seed)
        gains, f = [], statistic(spec0)[0]
        for law in (Gradient.SMOOTH, Gradient.STRAIGHT_THROUGH):
            options = dataclasses.replace(
                spec0.options,
                method=Method("gradient"),
                gradient=law,
                steps=args.steps or spec0.options.steps,
            )
            spec = dataclasses.replace(spec0, options=options)
            r = tune(spec, progress=None)
            last = r.history[-1]
            gains.append(r.gains)
            gap = last["objective"] / last["true_objective"] - 1
            per = evaluate_per_plant(
                spec, np.stack([np.exp(initial_log_gains(spec)), r.gains]), held
            )
            start, tuned = (float(f(np.asarray(row, float))) for row in per)
            print(
                f"{name[-18:]:18s} {law.value:17s} {last['objective']:10.5g} "
                f"{last['true_objective']:10.5g} {gap:+7.1%} {tuned:10.5g} "
                f"{tuned / start:8.1%} {r.wall_s:8.1f}",
                flush=True,
            )
        per = evaluate_per_plant(spec0, np.stack([gains[0], gains[1]]), held)
        pair = against_tuned(spec0, ["smooth", "straight-through"], per)[0]
        lo, hi = pair.ci95
        print(
            f"{name[-18:]:18s} straight-through / smooth held-out: ratio {pair.ratio:.3f} "
            f"[{lo:.3f}, {hi:.3f}] {pair.verdict}",
            flush=True,
        )


if __name__ == "__main__":
    main()
