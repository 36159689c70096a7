"""``jaxquad report paper|stability|helix|realism``: regenerate a report folder; realism is
a study folder (``--resume``, ``--force``), the others are written whole."""

from __future__ import annotations

from jaxquad._xla.cache import cache_short_run
from jaxquad.cli.common import (
    add_executor_flags,
    add_folder_flags,
    check_output_folder,
    executor_flags,
    executor_from_args,
    resumable,
)
from jaxquad.errors import ConfigError
from jaxquad.runs.folders import default_folder

NAME = "report"


HELP = (
    "regenerate a report: paper, stability, helix into reports/<which>; realism (a study of "
    "~15 min on 2 cores) into runs/realism unless --out"
)
DESCRIPTION = (
    "paper: the paper's figures; stability: condition (3.4) mapped over gain and parameter "
    "grids; helix: the position references' figures. realism: a study folder: sweeps/realism_wind.toml (mean wind x turbulence x "
    "sensor latency, 40 Monte Carlo plants per cell) flown by 26 configurations (paper, paper "
    "with aerodynamics, crazyflie; hold and helix; st-equivalent, st-implicit, smc, pid and "
    "the tuned gains of reports/tuning/tune_equivalent), then rotor faults and payload steps; "
    "14.5 minutes measured on 2 shared cores; writes runs/realism unless --out (make studies: "
    "reports/realism); --resume continues a killed run, --force starts over."
)


def add_parser(sub) -> None:
    """``jaxquad report paper|stability|helix|realism``: regenerate a report folder."""
    r = sub.add_parser(
        NAME,
        help=HELP,
        description=DESCRIPTION,
    )
    r.add_argument("which", choices=["paper", "stability", "helix", "realism"])
    r.add_argument(
        "--out",
        default=None,
        help="output folder (default reports/<which>; realism: runs/realism, git-ignored)",
    )
    add_folder_flags(r, "(realism only)")
    add_executor_flags(r)


def prepare(args) -> None:
    """Before any check: the persistent compilation cache (a report's runs are short)."""
    cache_short_run(0)


def run(args) -> int:
    default = default_folder("realism") if args.which == "realism" else f"reports/{args.which}"
    check_output_folder(args.out or default)
    if args.which != "realism" and (args.resume or args.force):
        flag = "--resume" if args.resume else "--force"
        raise ConfigError(
            flag, f"only for jaxquad report realism (a study folder), not {args.which}"
        )
    executor = executor_from_args(args)
    if args.which != "realism" and executor.name != "local":
        raise ConfigError(
            "--executor", f"only for jaxquad report realism (built from sweeps), not {args.which}"
        )
    if args.which == "helix":
        from jaxquad.reports.helix import write_helix_report

        print(f"wrote {write_helix_report(args.out or 'reports/helix')}")
        return 0
    if args.which == "realism":
        from jaxquad.runs.realism import write_realism_report
        from jaxquad.store.manifest import CLI

        out = args.out or default_folder("realism")
        path = resumable(
            f"jaxquad report realism --out {out} --resume{executor_flags(executor)}",
            lambda: write_realism_report(
                out, resume=args.resume, force=args.force, naming=CLI, **executor.kwargs()
            ),
        )
        print(f"wrote {path}")
        return 0
    if args.which == "stability":
        from jaxquad.reports.stability import write_report

        path = write_report(args.out or "reports/stability")
        print(f"wrote {path}")
        return 0
    from jaxquad.reports.paper import write_paper_report

    path = write_paper_report(args.out or "reports/paper")
    print(f"wrote {path}")
    return 0
