"""What ``jaxquad simulate`` prints: its output dict as strict JSON, or as a text table
(indices per channel, the position axes, the tilt limit, hold's gust rejection, the
verdict)."""

from __future__ import annotations

import json
import math

from jaxquad.metrics.indices import INDEX_NAMES
from jaxquad.physics.state import CHANNELS
from jaxquad.sim.settings import Settings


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
    vehicle = f"vehicle={out['vehicle']}  " if "vehicle" in out else ""
    lines = [
        f"{vehicle}controller={settings.controller}  reference={settings.reference}  "
        + (f"outer={settings.outer}  " if settings.position else "")
        + f"T={settings.T:g} s  "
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
        status = f"did not diverge but did NOT CONVERGE: {_unsettled(out)}"
    else:
        status = f"converged (every final error below {out['tolerance']:g}{_worst_position(out)})"
    position_error = out.get("position_error", {})
    for ax, m in out.get("position_metrics", {}).items():
        final = position_error.get(ax)
        lines.append(
            f"{ax:<8}"
            + "".join(f"{m[n]:>13.5g}" if n in m else f"{'-':>13}" for n in names)
            + (f"{final:>13.4g}" if final is not None else "")
        )
    if "tilt_limited" in out:
        lines.append(
            f"tilt limit active for {out['tilt_limited_time']:.3g} s"
            + (" (FLAGGED: the path needs more tilt than allowed)" if out["tilt_limited"] else "")
        )
    if "pos" in out["metrics"]:
        lines.append(_gust_line(out["metrics"]["pos"], settings.recovery_band, out["diverged"]))
    lines.append(f"peak rotor speed {out['peak_rpm']:.0f} rpm; {status}")
    return "\n".join(lines)


def _gust_line(g: dict, band: float, diverged: bool) -> str:
    """The gust-rejection indices of a ``hold`` flight, in words."""
    if math.isfinite(g["recovery_time"]):
        back = f"back within {band:g} m for good after {g['recovery_time']:.4g} s"
    else:
        back = f"NOT back within {band:g} m " + ("(failed)" if diverged else "by the end")
    return (
        f"gust rejection from t = {g['t_gust']:.4g} s: peak deviation "
        f"{g['peak_deviation']:.4g} m, {back}"
    )


def _unsettled(out: dict) -> str:
    """The channels whose |final error| is at or above the tolerance, each with its final
    error, e.g. ``theta final error 1.08 (tolerance 0.05)``."""
    from jaxquad.sim.convergence import over_tolerance

    tol = out["tolerance"]
    over = over_tolerance(out["final_error"], tol)
    return (over or "a final error at or above the tolerance") + f" (tolerance {tol:g})"


def _worst_position(out: dict) -> str:
    """Position references: ``; worst final position error 0.4 m in x (tolerance 0.5 m)``;
    "" for an angle reference."""
    errors = out.get("position_error")
    if not errors:
        return ""
    axis = max(errors, key=lambda ax: abs(errors[ax]))
    tolerance = out["settings"]["position_tolerance"]
    return (
        f"; worst final position error {abs(errors[axis]):.3g} m in {axis} "
        f"(tolerance {tolerance:g} m)"
    )
