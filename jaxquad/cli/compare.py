"""``jaxquad compare FILE``: every controller tuned alike and flown on one held-out
population; writes results.parquet and summary.md."""

from __future__ import annotations

from jaxquad.cli.common import (
    add_executor_flags,
    add_folder_flags,
    check_output_folder,
    executor_flags,
    executor_from_args,
    resumable,
    use_all_cores,
)
from jaxquad.runs.folders import default_folder

NAME = "compare"


def add_parser(sub) -> None:
    """``jaxquad compare FILE``: tune every controller alike, fly all on one population."""
    cmp = sub.add_parser(
        NAME, help="tune every controller alike and fly all on one held-out population"
    )
    cmp.add_argument("spec", help="comparison spec (sweeps/compare_controllers.toml)")
    cmp.add_argument(
        "--out", default=None, help="output folder (default runs/compare, git-ignored)"
    )
    add_folder_flags(cmp)
    add_executor_flags(cmp)


def prepare(args) -> None:
    """Before any check: one CPU device per core."""
    use_all_cores()


def run(args) -> int:
    from jaxquad.runs.compare import run_compare
    from jaxquad.store.manifest import CLI
    from jaxquad.studies.compare import load_compare_spec

    executor = executor_from_args(args)
    spec = load_compare_spec(args.spec)
    out = args.out or default_folder("compare")
    check_output_folder(out)
    df = resumable(
        f"jaxquad compare {args.spec} --out {out} --resume{executor_flags(executor)}",
        lambda: run_compare(
            spec,
            out,
            progress=lambda line: print(line, flush=True),
            resume=args.resume,
            force=args.force,
            naming=CLI,
            **executor.kwargs(),
        ),
    )
    print(f"{len(df)} flights of plants; wrote {out}/results.parquet and {out}/summary.md")
    return 0
