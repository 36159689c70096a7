"""``jaxquad simulate``: one vehicle, its indices and verdict as a table or JSON, optional
plots and trajectory; its parser, the gains file it reads and its exit statuses (documented
in the README: 0 converged, 3 diverged, 4 flew to the end but did not converge).
"""

from __future__ import annotations

import json
import math
import sys

from jaxquad._xla.cache import cache_short_run
from jaxquad.cli_paths import check_output_file
from jaxquad.control.registry import CONTROLLERS, check_gain_keys
from jaxquad.errors import ConfigError
from jaxquad.physics.state import CHANNELS
from jaxquad.references.registry import check_reference_keys
from jaxquad.sim.convergence import TOLERANCE, judge
from jaxquad.sim.indices import INDEX_NAMES
from jaxquad.sim.settings import AERO_MOMENTS, LAWS, REFERENCES, Settings

#: Exit status of ``jaxquad simulate`` when the vehicle diverged (scripts can tell).
EXIT_DIVERGED = 3
#: ... when it flew to the end but did not converge (a final error above the tolerance, or
#: a position flight lost: off its path by more than the position tolerance).
EXIT_NOT_CONVERGED = 4


def add_simulate(sub) -> None:
    """``jaxquad simulate``: one vehicle, its indices as a table or JSON, optional plots."""
    s = sub.add_parser("simulate", help="simulate one vehicle and print its indices")
    s.add_argument(
        "--controller",
        choices=tuple(CONTROLLERS),
        default=None,
        help="control law (default st-equivalent; docs/controllers.md)",
    )
    s.add_argument(
        "--law",
        choices=LAWS,
        default=None,
        help="older name of the two super-twisting laws: paper = st-paper, equivalent = "
        "st-equivalent",
    )
    s.add_argument("--reference", choices=REFERENCES, default="attitude", help="reference to track")
    s.add_argument("--T", type=float, default=10.0, help="horizon [s]")
    s.add_argument("--dt", type=float, default=1e-3, help="plant RK4 step [s]")
    s.add_argument(
        "--dt-ctrl", type=float, default=None, help="controller sample time [s]; None: equal to dt"
    )
    s.add_argument(
        "--aero-moment", choices=AERO_MOMENTS, default="signed", help="form of the drag moment"
    )
    s.add_argument("--x64", action="store_true", help="float64 (default float32)")
    s.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a leaf, e.g. plant.m=0.6, gains.z.lambda=40 (repeatable)",
    )
    s.add_argument("--gains", metavar="FILE", help="gains TOML file ([z] lambda=..., alpha=...)")
    s.add_argument("--json", action="store_true", help="print one JSON object")
    s.add_argument(
        "--trajectory",
        metavar="FILE",
        help="write the time series (every control sample) to FILE.csv or FILE.parquet",
    )
    s.add_argument(
        "--plot",
        metavar="FILE.png",
        help="save tracking and input plots (and, for "
        "position references, FILE_path.png: 3D path and per-axis errors)",
    )
    s.add_argument(
        "--yaw",
        choices=["constant", "path"],
        default="constant",
        help="position references: yaw set-point",
    )
    s.add_argument(
        "--start",
        choices=["trajectory", "rest"],
        default="trajectory",
        help="position references: start on the path or at rest",
    )
    s.add_argument(
        "--allow-inert",
        action="store_true",
        help="run although a --set key changes no recorded output (listed in the output)",
    )
    s.add_argument(
        "--tolerance",
        type=float,
        default=TOLERANCE,
        help="converged: every channel's |final error| below this [m, rad]",
    )
    s.add_argument(
        "--position-tolerance",
        type=float,
        default=0.5,
        help="position references: converged also needs every final |p_ref - p| below this "
        "[m]; a flight that ends outside it is lost",
    )


def load_gains_file(path: str, controller: str | None = None):
    """Read a gains TOML file into :class:`~jaxquad.physics.params.Gains`; warn on stderr when
    its ``[tuned_for]`` controller is not ``controller`` (gains of one law mean little under
    another; files written before the controller family say ``law = "equivalent"``)."""
    from jaxquad.control.registry import LAW_ALIASES, check_gain_keys
    from jaxquad.physics.param_keys import gains_from_mapping
    from jaxquad.studies.spec_values import read_toml

    table = read_toml(path)
    tuned_for = table.get("tuned_for")
    tuned = None
    if isinstance(tuned_for, dict):
        tuned = tuned_for.get("controller", tuned_for.get("law"))
        tuned = LAW_ALIASES.get(tuned, tuned)
    if controller is not None and tuned is not None and tuned != controller:
        print(
            f"jaxquad: warning: {path} was tuned for the {tuned!r} controller; running "
            f"{controller!r}",
            file=sys.stderr,
        )
    gains = gains_from_mapping(table)
    if controller is not None:
        entries = table.get("gains", table)
        check_gain_keys(
            [
                f"gains.{ch}.{name}"
                for ch, names in entries.items()
                if ch != "tuned_for" and isinstance(names, dict)
                for name in names
            ],
            controller,
        )
    return gains


def cmd_simulate(args) -> int:
    import dataclasses

    from jaxquad.physics.param_base import public_name
    from jaxquad.physics.param_keys import parse_assignments, with_values
    from jaxquad.physics.params import Params
    from jaxquad.sim.batch import simulate

    if args.controller and args.law:
        raise ConfigError("--law", "give --controller or --law (its older name), not both")
    settings = Settings(
        T=args.T,
        dt=args.dt,
        dt_ctrl=args.dt_ctrl,
        controller=args.controller or "st-equivalent",
        law=args.law,
        reference=args.reference,
        aero_moment=args.aero_moment,
        x64=args.x64,
        yaw=args.yaw,
        start=args.start,
        position_tolerance=args.position_tolerance,
    )
    check_tolerance(args.tolerance, "--tolerance")
    cache_short_run(settings.n_steps)
    if args.plot is not None:
        check_output_file(args.plot, "--plot")
    if args.trajectory is not None:
        check_output_file(args.trajectory, "--trajectory")
        if not args.trajectory.endswith((".csv", ".parquet")):
            raise ConfigError("--trajectory", f"{args.trajectory}: allowed: FILE.csv, FILE.parquet")
    if args.gains == "":
        raise ConfigError("--gains", "empty file name")
    params = Params()
    if args.gains:
        params = dataclasses.replace(params, gains=load_gains_file(args.gains, settings.controller))
    overrides = parse_assignments(args.set, params)
    check_reference_keys(overrides, settings)
    check_gain_keys(overrides, settings.controller)
    params = with_values(params, overrides)
    from jaxquad.sim.features import with_features
    from jaxquad.sim.inert import check_inert, inert_keys

    run_settings = with_features(params, settings)
    if args.allow_inert:
        inert = inert_keys(list(overrides), [run_settings])
    else:
        check_inert(list(overrides), [run_settings])
        inert = []
    if args.trajectory:
        settings = dataclasses.replace(settings, record_every=1)
    elif args.plot:
        from jaxquad.reports.plotting import record_every_for

        settings = dataclasses.replace(settings, record_every=record_every_for(settings.n_ctrl))
    result = simulate(params, settings)
    out = result.to_dict()
    verdict = judge(result.columns(), args.tolerance, settings.position_tolerance)
    out["converged"] = bool(verdict["converged"])
    out["lost"] = str(verdict["lost"]) or None
    out["t_lost"] = None if out["lost"] is None else float(verdict["t_lost"])
    out["tolerance"] = args.tolerance
    out["settings"] = dataclasses.asdict(settings)
    out["overrides"] = {public_name(k): v for k, v in overrides.items()}
    if inert:
        out["inert"] = [public_name(k) for k in inert]
    if args.gains:
        out["gains_file"] = args.gains
    if args.plot:
        from jaxquad.reports.plotting import plot_rollout

        title = (
            f"controller={settings.controller}, reference={settings.reference}, "
            f"dt={settings.dt:g} s"
        )
        if out["overrides"] or args.gains:
            shown = [f"{k}={v:g}" for k, v in out["overrides"].items()]
            title += "\n" + ", ".join(([f"gains {args.gains}"] if args.gains else []) + shown)
        failure = (float(out["t_diverged"]), out["reason"]) if out["diverged"] else None
        plot_rollout(result.trajectory, args.plot, title=title, failure=failure)
    if args.trajectory:
        frame = result.trajectory.to_frame()
        if args.trajectory.endswith(".csv"):
            frame.to_csv(args.trajectory, index=False)
        else:
            frame.to_parquet(args.trajectory, index=False)
    if args.json:
        print(strict_json(out))
    else:
        print(format_table(out, settings))
    if out["diverged"]:
        return EXIT_DIVERGED
    return 0 if out["converged"] else EXIT_NOT_CONVERGED


def check_tolerance(value: float, flag: str) -> None:
    """Refuse a convergence tolerance that is not a finite number > 0."""
    if not (math.isfinite(value) and value > 0):
        raise ConfigError(flag, f"value {value!r} is out of range; allowed: a finite number > 0")


def strict_json(obj) -> str:
    """JSON that any standard parser accepts: a value that does not exist (NaN, inf) is null."""

    def clean(x):
        if isinstance(x, dict):
            return {k: clean(v) for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return [clean(v) for v in x]
        if isinstance(x, float) and not math.isfinite(x):
            return None
        return x

    return json.dumps(clean(obj), allow_nan=False)


def format_table(out: dict, settings: Settings) -> str:
    """Readable text table of a :meth:`Result.to_dict` output."""
    names = list(INDEX_NAMES)
    head = f"{'channel':<8}" + "".join(f"{n:>13}" for n in names) + f"{'final_error':>13}"
    lines = [
        f"controller={settings.controller}  reference={settings.reference}  T={settings.T:g} s  "
        f"dt={settings.dt:g} s  dt_ctrl={settings.dt_ctrl:g} s  "
        f"{'float64' if settings.x64 else 'float32'}",
        head,
        "-" * len(head),
    ]
    for ch in CHANNELS:
        m = out["metrics"][ch]
        lines.append(
            f"{ch:<8}"
            + "".join(f"{m[n]:>13.5g}" for n in names)
            + f"{out['final_error'][ch]:>13.4g}"
        )
    if out["diverged"]:
        status = f"DIVERGED at t = {out['t_diverged']:.4g} s ({out['reason']})"
    elif out["lost"]:
        status = (
            f"did not diverge but LOST: {out['lost']} left the position tolerance of "
            f"{settings.position_tolerance:g} m for good at t = {out['t_lost']:.4g} s "
            f"(final error {out['position_error'][out['lost']]:.3g} m)"
        )
    elif not out["converged"]:
        status = (
            f"did not diverge but did NOT CONVERGE: a final error at or above the tolerance "
            f"{out['tolerance']:g}"
        )
    else:
        status = f"converged (every final error below {out['tolerance']:g})"
    for ax, m in out.get("position_metrics", {}).items():
        lines.append(
            f"{ax:<8}" + "".join(f"{m[n]:>13.5g}" if n in m else f"{'-':>13}" for n in names)
        )
    if "tilt_limited" in out:
        lines.append(
            f"tilt limit active for {out['tilt_limited_time']:.3g} s"
            + (" (FLAGGED: the path needs more tilt than allowed)" if out["tilt_limited"] else "")
        )
    lines.append(f"peak rotor speed {out['peak_rpm']:.0f} rpm; {status}")
    return "\n".join(lines)
