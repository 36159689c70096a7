"""``jaxquad tune FILE``: gains tuned with optax through the rollout, scored on held-out
plants; writes gains.toml, summary.md and convergence.png."""

from __future__ import annotations

from jaxquad.cli.common import add_folder_flags, check_output_folder, resumable, use_all_cores

NAME = "tune"


def add_parser(sub) -> None:
    """``jaxquad tune FILE``: gains tuned with optax through the rollout."""
    t = sub.add_parser(NAME, help="tune gains with optax through the rollout")
    t.add_argument("spec", metavar="FILE", help="tuning spec, e.g. sweeps/tune_equivalent.toml")
    t.add_argument("--out", help="output folder (default reports/tuning/<spec name>)")
    add_folder_flags(t)
    t.add_argument(
        "--devices",
        type=int,
        default=None,
        help="local devices to split each batch of plants over (default: all)",
    )


def prepare(args) -> None:
    """Before any check: one CPU device per core, for the batches of plants."""
    use_all_cores()


def run(args) -> int:
    from jaxquad.runs.tune import default_out, run_tuning
    from jaxquad.spec.tune import load_tune_spec
    from jaxquad.store.manifest import CLI

    spec = load_tune_spec(args.spec)
    out = args.out or default_out(spec)
    check_output_folder(out)
    _, held = resumable(
        f"jaxquad tune {args.spec} --out {out} --resume",
        lambda: run_tuning(
            spec,
            out,
            progress=lambda line: print(line, flush=True),
            devices=args.devices,
            resume=args.resume,
            force=args.force,
            naming=CLI,
        ),
    )
    for lab, v, r in zip(held.labels, held.heldout_objective, held.change_vs_initial):
        print(f"held-out {lab}: {v:.5g} ({r:+.1%} vs initial)")
    if held.target:
        print(held.target)
    for warning in held.warnings:
        print(f"WARNING: {warning}")
    print(f"wrote {out}/gains.toml, {out}/summary.md, {out}/convergence.png")
    return 0
