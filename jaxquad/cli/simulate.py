"""``jaxquad simulate``: one vehicle, its indices and verdict as a table or JSON, optional
plots and trajectory; its parser, the gains file it reads and its exit statuses (documented
in the README: 0 converged, 3 diverged, 4 flew to the end but did not converge).

The command in named steps: :func:`settings_from_args` (the static Settings), the output
checks, :func:`params_from_args` (vehicle preset, gains file, ``--set``, inert keys), the recording the
outputs need, the run, :func:`output_dict` (indices, verdict, provenance), the files
(plot, trajectory), the print and :func:`exit_status`.
"""

from __future__ import annotations

import math

from jaxquad._xla.cache import cache_short_run
from jaxquad.cli.common import EXIT_DIVERGED, EXIT_NOT_CONVERGED, check_output_file
from jaxquad.cli.simulate_output import format_table, strict_json
from jaxquad.control.registry import CONTROLLERS, check_gain_keys
from jaxquad.errors import ConfigError
from jaxquad.references.gust_rejection import GUST_REFERENCES, RECOVERY_BAND
from jaxquad.references.outer_loop import OUTER_LOOPS
from jaxquad.references.registry import check_reference_keys
from jaxquad.sim.convergence import TOLERANCE
from jaxquad.sim.settings import AERO_MOMENTS, LAWS, RATES, REFERENCES, Settings

NAME = "simulate"


def add_parser(sub) -> None:
    """``jaxquad simulate``: one vehicle, its indices as a table or JSON, optional plots."""
    s = sub.add_parser(NAME, help="simulate one vehicle and print its indices")
    _add_flight_flags(s)
    _add_value_flags(s)
    _add_output_flags(s)
    _add_position_flags(s)
    _add_verdict_flags(s)


def _add_flight_flags(s) -> None:
    """What flies: controller, reference, horizon, steps, drag moment, precision."""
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
        "--rates",
        choices=RATES,
        default="measured",
        help="the channel rates the controller sees: measured, or from a differentiator of "
        "the sensed angles (needs a sensor.* key)",
    )
    s.add_argument(
        "--seed",
        type=int,
        default=0,
        help="seed of the random parts (measurement noise, turbulence), integer 0..2^32-1",
    )
    s.add_argument(
        "--variant",
        type=int,
        default=0,
        help="draw the random parts of this variant of --seed (a sweep row's `variant`), so "
        "one row of a sweep with that seed replays alone",
    )


def _add_value_flags(s) -> None:
    """The parameter values: the vehicle preset, ``--set`` leaves and a gains file."""
    s.add_argument(
        "--vehicle",
        default="paper",
        metavar="NAME",
        help="vehicle preset: plant, model, rotor limits and gains (jaxquad vehicles lists "
        "them; --set and --gains apply after it)",
    )
    s.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a leaf, e.g. plant.m=0.6, gains.z.lambda=40 (repeatable)",
    )
    s.add_argument("--gains", metavar="FILE", help="gains TOML file ([z] lambda=..., alpha=...)")


def _add_output_flags(s) -> None:
    """What it writes: JSON instead of the table, the time series, plots."""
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


def _add_position_flags(s) -> None:
    """Position references only: the outer loop, the yaw set-point and the start."""
    s.add_argument(
        "--outer",
        choices=tuple(OUTER_LOOPS),
        default=None,
        help=f"position references: the outer loop (default {Settings.outer}: PD with an "
        "integral of the position error and anti-windup; pd: no integral, a steady wind "
        "leaves an offset; st: super-twisting; jaxquad.references.outer_loop)",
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


def _add_verdict_flags(s) -> None:
    """The checks and the verdict: inert keys, the convergence tolerances."""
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
    s.add_argument(
        "--recovery-band",
        type=float,
        default=None,
        help=f"hold: the band of |p_ref - p| [m] the recovery time after a gust is measured to "
        f"(default {RECOVERY_BAND:g})",
    )


def run(args) -> int:
    """``jaxquad simulate``: check everything, fly, print; the exit status is the verdict."""
    from jaxquad.sim.batch import simulate

    settings = settings_from_args(args)
    check_tolerance(args.tolerance, "--tolerance")
    cache_short_run(settings.n_steps)
    _check_outputs(args)
    params, overrides, inert = params_from_args(args, settings)
    settings = _recording(args, settings)
    result = simulate(params, settings, seed=args.seed, variant=args.variant)
    out = output_dict(args, result, settings, overrides, inert, params)
    if args.plot:
        _write_plot(args, result, out, settings)
    if args.trajectory:
        _write_trajectory(args.trajectory, result)
    print(strict_json(out) if args.json else format_table(out, settings))
    return exit_status(out)


def settings_from_args(args) -> Settings:
    """The static :class:`Settings` of the flags (``--law``: the older ``--controller``)."""
    if args.controller and args.law:
        raise ConfigError("--law", "give --controller or --law (its older name), not both")
    return Settings(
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
        outer=_outer(args),
        position_tolerance=args.position_tolerance,
        recovery_band=recovery_band(args.recovery_band, args.reference),
        rates=args.rates,
    )


def _outer(args) -> str:
    """``--outer``: the default when not given; refused for an angle reference (no outer
    loop flies it)."""
    from jaxquad.references.registry import POSITION_REFERENCES

    if args.outer is None:
        return Settings.outer
    if args.reference not in POSITION_REFERENCES:
        raise ConfigError(
            "--outer",
            f"not read by reference {args.reference!r}: the outer loop flies only position "
            f"references ({', '.join(POSITION_REFERENCES)})",
        )
    return args.outer


def recovery_band(value: float | None, reference: str) -> float:
    """``--recovery-band``: the default when not given; refused for a reference without the
    gust-rejection indices (it would change nothing)."""
    if value is None:
        return RECOVERY_BAND
    if reference not in GUST_REFERENCES:
        raise ConfigError(
            "--recovery-band",
            f"not read by reference {reference!r}: the recovery time exists for "
            f"{', '.join(GUST_REFERENCES)}",
        )
    return value


#: The figure formats ``--plot`` writes (matplotlib's raster and vector backends' common ones).
PLOT_FORMATS = ("png", "pdf", "svg", "jpg", "jpeg", "eps", "ps", "tif", "tiff", "webp")


def _check_outputs(args) -> None:
    """Refuse a ``--plot`` or ``--trajectory`` that cannot be written and an empty
    ``--gains``, before anything runs."""
    if args.plot is not None:
        check_output_file(args.plot, "--plot", PLOT_FORMATS)
    if args.trajectory is not None:
        check_output_file(args.trajectory, "--trajectory")
        if not args.trajectory.endswith((".csv", ".parquet")):
            raise ConfigError("--trajectory", f"{args.trajectory}: allowed: FILE.csv, FILE.parquet")
    if args.gains == "":
        raise ConfigError("--gains", "empty file name")


def params_from_args(args, settings: Settings):
    """The flight's ``(params, overrides, inert)``: the vehicle preset's parameters, the
    gains file (over the preset's gains), then the ``--set`` overrides (checked against the reference and the controller); a key
    that changes no recorded output is refused, or with ``--allow-inert`` listed in
    ``inert``."""

    from jaxquad.cli.gains_file import load_gains_file
    from jaxquad.physics.param_keys import outer_keys_of_mapping, parse_assignments, with_values
    from jaxquad.physics.presets import check_vehicle, vehicle_params
    from jaxquad.spec.values import read_toml

    check_vehicle(args.vehicle, "--vehicle")
    params = vehicle_params(args.vehicle)
    file_keys = []
    if args.gains:
        params = load_gains_file(args.gains, settings.controller, params, args.vehicle)
        file_keys = outer_keys_of_mapping(read_toml(args.gains))
    overrides = parse_assignments(args.set, params)
    check_reference_keys(file_keys, settings)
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
    return params, overrides, inert


def _recording(args, settings: Settings) -> Settings:
    """``settings`` recording what the outputs need: every sample for ``--trajectory``, a
    plot's share of them for ``--plot``, else nothing."""
    import dataclasses

    if args.trajectory:
        return dataclasses.replace(settings, record_every=1)
    if args.plot:
        from jaxquad.reports.plotting import record_every_for

        return dataclasses.replace(settings, record_every=record_every_for(settings.n_ctrl))
    return settings


def output_dict(
    args, result, settings: Settings, overrides: dict, inert: list, params=None
) -> dict:
    """What ``jaxquad simulate`` prints (as JSON, or as the table): the result's indices,
    the verdict (converged, lost and when), the tolerance, the settings as run (with the
    optional parts the parameters switched on, :func:`~jaxquad.sim.features.with_features`:
    the object :func:`~jaxquad.sim.batch.simulate` flew), the seed and variant, the
    overrides, the inert keys and the gains file."""
    import dataclasses

    from jaxquad.physics.param_base import public_name
    from jaxquad.sim.features import with_features

    if params is not None:
        settings = with_features(params, settings)

    out = result.to_dict(args.tolerance, settings.position_tolerance)
    out["tolerance"] = args.tolerance
    out["settings"] = dataclasses.asdict(settings)
    out["seed"], out["variant"] = args.seed, args.variant
    if args.vehicle != "paper":  # recorded only off the default, so paper output is as it was
        out["vehicle"] = args.vehicle
    out["overrides"] = {public_name(k): v for k, v in overrides.items()}
    if inert:
        out["inert"] = [public_name(k) for k in inert]
    if args.gains:
        out["gains_file"] = args.gains
    if settings.position and settings.outer == "st" and params is not None:
        from jaxquad.stability.outer import outer_condition

        # (3.4) for the position loop, a priori from the run's wind and vehicle
        out["outer_stability"] = outer_condition(params, settings.stability_q)
    return out


def _write_plot(args, result, out: dict, settings: Settings) -> None:
    """The tracking and input plots of ``--plot``, titled with the run's choices."""
    from jaxquad.reports.plotting import plot_rollout

    title = (
        f"controller={settings.controller}, reference={settings.reference}, "
        + (f"outer={settings.outer}, " if settings.position else "")
        + f"dt={settings.dt:g} s"
    )
    if args.vehicle != "paper":
        title = f"vehicle={args.vehicle}, {title}"
    if out["overrides"] or args.gains:
        shown = [f"{k}={v:g}" for k, v in out["overrides"].items()]
        title += "\n" + ", ".join(([f"gains {args.gains}"] if args.gains else []) + shown)
    failure = (float(out["t_diverged"]), out["reason"]) if out["diverged"] else None
    plot_rollout(result.trajectory, args.plot, title=title, failure=failure)


def _write_trajectory(path: str, result) -> None:
    """The time series of ``--trajectory``: CSV or parquet, by the name's ending."""
    frame = result.trajectory.to_frame()
    if path.endswith(".csv"):
        frame.to_csv(path, index=False)
    else:
        frame.to_parquet(path, index=False)


def exit_status(out: dict) -> int:
    """0 converged, :data:`EXIT_DIVERGED`, else :data:`EXIT_NOT_CONVERGED`."""
    if out["diverged"]:
        return EXIT_DIVERGED
    return 0 if out["converged"] else EXIT_NOT_CONVERGED


def check_tolerance(value: float, flag: str) -> None:
    """Refuse a convergence tolerance that is not a finite number > 0."""
    if not (math.isfinite(value) and value > 0):
        raise ConfigError(flag, f"value {value!r} is out of range; allowed: a finite number > 0")
