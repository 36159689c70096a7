"""``jaxquad tune FILE``: gains tuned with optax through the rollout, scored on held-out
plants; writes history.parquet, gains.toml, tuning.json, summary.md, convergence.png and
sensitivity.png (``--steps``, ``--plants``, ``--baselines``: :mod:`jaxquad.spec.tune_run`;
``--seeds``: seeds of every stochastic search, :func:`jaxquad.runs.tune.run_tuning`)."""

from __future__ import annotations

from jaxquad.cli.common import add_folder_flags, check_output_folder, resumable, use_all_cores
from jaxquad.spec.tune_options import Method

NAME = "tune"


def add_parser(sub) -> None:
    """``jaxquad tune FILE``: gains tuned with optax through the rollout."""
    t = sub.add_parser(
        NAME,
        help="tune gains on training plants (default: sep-CMA-ES on the true law; --method gradient: optax through the rollout), judged on held-out plants",
    )
    t.add_argument("spec", metavar="FILE", help="tuning spec, e.g. sweeps/tune_equivalent.toml")
    t.add_argument("--out", help="output folder (default runs/tuning/<spec name>, git-ignored)")
    add_folder_flags(t)
    t.add_argument(
        "--steps", type=int, default=None, help="iterations (default: the spec's [tune] steps)"
    )
    t.add_argument(
        "--plants",
        type=int,
        default=None,
        help="training plants per step (default: the spec's [montecarlo] samples)",
    )
    t.add_argument(
        "--method",
        default=None,
        help="how the gains are searched: "
        + ", ".join(m.value for m in Method)
        + " (default: the spec's [tune] method)",
    )
    t.add_argument(
        "--baselines",
        choices=("none", "cmaes", "all"),  # jaxquad.spec.tune_run.BASELINE_CHOICES
        default="all",
        help="derivative-free baselines after the tuning: none, cmaes, or all (CMA-ES and "
        "TPE; the default)",
    )
    t.add_argument(
        "--seeds",
        type=int,
        default=1,
        help="seeds of every stochastic search (random search, CMA-ES, TPE, and the tuner's "
        "method when it draws at random); the summary gives their spread (default 1)",
    )
    t.add_argument(
        "--no-progress",
        action="store_true",
        help="no progress bar on stderr, no line per iteration",
    )
    t.add_argument(
        "--devices",
        type=int,
        default=None,
        help="local devices to split each batch of plants over (default: all)",
    )


def prepare(args) -> None:
    """Before any check: one CPU device per core, for the batches of plants."""
    use_all_cores()


def _run_flags(args) -> str:
    """The run flags given, as the resume line must repeat them (they are the identity's)."""
    names = ("steps", "plants", "method")
    out = "".join(f" --{k} {getattr(args, k)}" for k in names if getattr(args, k))
    out += f" --baselines {args.baselines}" if args.baselines != "all" else ""
    return out + (f" --seeds {args.seeds}" if args.seeds != 1 else "")


def run(args) -> int:
    from jaxquad.runs.tune import default_out, run_tuning
    from jaxquad.spec.tune import load_tune_spec
    from jaxquad.store.manifest import CLI

    spec = load_tune_spec(args.spec)
    out = args.out or default_out(spec)
    check_output_folder(out)
    _, held = resumable(
        f"jaxquad tune {args.spec} --out {out}{_run_flags(args)} --resume",
        lambda: run_tuning(
            spec,
            out,
            progress=None if args.no_progress else (lambda line: print(line, flush=True)),
            devices=args.devices,
            baselines=args.baselines,
            resume=args.resume,
            force=args.force,
            naming=CLI,
            steps=args.steps,
            plants=args.plants,
            bar=not args.no_progress,
            method=args.method,
            seeds=args.seeds,
        ),
    )
    for lab, v, r in zip(held.labels, held.heldout_objective, held.change_vs_initial):
        print(f"held-out {lab}: {v:.5g} ({r:+.1%} vs initial)")
    for row in held.paired:
        lo, hi = row["ci95"]
        print(
            f"paired, tuned gains / {row['baseline']}: {row['statistic']} ratio "
            f"{row['ratio']:.4g} (95 % CI {lo:.4g}-{hi:.4g}): {row['verdict']}"
        )
    for target in (held.wall_target, held.target):
        if target:
            print(target)
    for warning in held.warnings:
        print(f"WARNING: {warning}")
    print(f"wrote {out}/history.parquet, {out}/gains.toml, {out}/tuning.json and the report")
    return 0
