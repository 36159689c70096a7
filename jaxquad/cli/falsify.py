"""``jaxquad falsify FILE``: a box of leaves searched for the worst variant (Monte Carlo,
gradient ascent, CMA-ES); writes summary.md and worst.parquet."""

from __future__ import annotations

from jaxquad.cli.common import add_folder_flags, check_output_folder, resumable

NAME = "falsify"


def add_parser(sub) -> None:
    """``jaxquad falsify FILE``: search a box of leaves for the worst variant."""
    fz = sub.add_parser(NAME, help="search a box of leaves for the worst variant")
    fz.add_argument("spec", help="falsification spec (sweeps/falsify_*.toml)")
    fz.add_argument(
        "--out", default=None, help="output folder (default runs/falsify/<name>, git-ignored)"
    )
    add_folder_flags(fz)
    fz.add_argument(
        "--methods", default="montecarlo,gradient,cmaes", help="comma-separated methods to run"
    )


def run(args) -> int:
    from jaxquad.runs.falsify import default_out, run_falsify
    from jaxquad.store.manifest import CLI
    from jaxquad.studies.falsify_spec import check_methods, load_falsify_spec

    spec = load_falsify_spec(args.spec)
    methods = check_methods([m.strip() for m in args.methods.split(",") if m.strip()])
    out = args.out or default_out(spec)
    check_output_folder(out)
    resumable(
        f"jaxquad falsify {args.spec} --out {out} --methods {','.join(methods)} --resume",
        lambda: run_falsify(
            spec,
            out,
            methods,
            progress=lambda line: print(line, flush=True),
            resume=args.resume,
            force=args.force,
            naming=CLI,
        ),
    )
    print(f"wrote {out}/summary.md and {out}/worst.parquet")
    return 0
