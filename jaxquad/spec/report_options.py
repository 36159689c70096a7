"""The ``[report]`` section of a spec: which index ranks the variants, which ones get a
heatmap, over which two axes, with which per-cell statistic and convergence tolerance."""

from __future__ import annotations

import math
from dataclasses import dataclass

from jaxquad.references.gust_rejection import CHANNEL as GUST
from jaxquad.references.gust_rejection import GUST_INDICES, GUST_REFERENCES, RECOVERY_BAND
from jaxquad.spec.values import STATIC_AXES, is_number, leaf_key, public_key, spec_error

REPORT_KEYS = {
    "index",
    "heatmaps",
    "axes",
    "statistic",
    "tolerance",
    "position_tolerance",
    "recovery_band",
    "replay",
}
#: Most variants of each end (best, worst) ``replay`` may draw.
MAX_REPLAY = 10
STATISTICS = ("mean", "median", "p95", "max")


@dataclass(frozen=True)
class ReportOptions:
    """Validated ``[report]`` options (:func:`parse_report`).

    Attributes:
        index: result column that ranks best and worst variants (``z.ISE``, ``peak_rpm``).
        heatmaps: index columns to draw a heatmap of; empty: only ``index``.
        axes: canonical keys of the varied quantities on the figures' x and y axes.
        statistic: per-cell statistic of a heatmap, one of :data:`STATISTICS`.
        tolerance: "converged" means not diverged and every |final error| below this (in the
            channel's unit: m or rad). position_tolerance: position references: converged
            also needs every final |p_ref - p| below this [m]; a flight that ends outside it
            is lost (:mod:`jaxquad.sim.convergence`).
        recovery_band: ``hold``: the band [m] of |p_ref - p| the recovery time after a gust
            is measured to (:mod:`jaxquad.references.gust_rejection`).
        replay: simulate again and draw the trajectories of this many best and worst variants
            by ``index`` (0: none; :mod:`jaxquad.reports.replay`).
    """

    index: str = "z.ISE"
    heatmaps: tuple[str, ...] = ()
    axes: tuple[str, ...] = ()
    statistic: str = "mean"
    tolerance: float = 0.05
    position_tolerance: float = 0.5
    recovery_band: float = RECOVERY_BAND
    replay: int = 0

    @property
    def heatmap_indices(self) -> tuple[str, ...]:
        """The index columns that get a heatmap: ``heatmaps``, or ``(index,)`` if empty."""
        return self.heatmaps or (self.index,)


#: Condition (3.4) columns that can be drawn like an index when ``stability = true``.
STABILITY_COLUMNS = (
    "cond_holds",
    "lambda_margin",
    "alpha_margin",
    "apriori.cond_holds",
    "apriori.lambda_margin",
    "apriori.alpha_margin",
)


def parse_report(
    rep: dict,
    varied: list[str],
    path: str,
    stability: bool = False,
    position: bool = False,
    step: bool = False,
    gust: bool = False,
) -> ReportOptions:
    """Validate the ``[report]`` table ``rep`` of the spec ``path`` whose varied keys
    (canonical, grid axes first) are ``varied``; with ``stability`` the (3.4) columns
    (:data:`STABILITY_COLUMNS`, per channel) may be drawn too; with ``position`` (a position
    reference) the x and y indices too; with ``step`` (a step reference) the step-response
    indices too; with ``gust`` (``hold``) the gust-rejection indices too, and
    ``recovery_band`` may be given."""
    for k in set(rep) - REPORT_KEYS:
        raise spec_error(
            path, f"[report] {k}", f"unknown key; allowed: {', '.join(sorted(REPORT_KEYS))}"
        )
    index = rep.get("index", "z.ISE")
    heatmaps = _string_list(rep.get("heatmaps", []), "heatmaps", path)
    statistic = rep.get("statistic", "mean")
    if not isinstance(index, str):
        raise spec_error(path, "[report] index", f"value {index!r} is not a string")
    _check_indices([index], "index", path, position=position, step=step, gust=gust)
    _check_indices(heatmaps, "heatmaps", path, stability, position, step, gust)
    tolerance, position_tolerance = _tolerances(rep, path)
    band = _recovery_band(rep, path, gust)
    replay = _replay(rep, path)
    if not isinstance(statistic, str) or statistic not in STATISTICS:
        raise spec_error(
            path,
            "[report] statistic",
            f"unknown value {statistic!r}; allowed: {', '.join(STATISTICS)}",
        )
    axes = _axes(rep, varied, path)
    return ReportOptions(
        index=index,
        heatmaps=tuple(heatmaps or ()),
        axes=tuple(axes),
        statistic=statistic,
        tolerance=float(tolerance),
        position_tolerance=float(position_tolerance),
        recovery_band=band,
        replay=replay,
    )


def _tolerances(rep: dict, path: str) -> tuple[float, float]:
    """``tolerance`` [m or rad] and ``position_tolerance`` [m]: finite and > 0."""
    tolerance = rep.get("tolerance", 0.05)
    position_tolerance = rep.get("position_tolerance", 0.5)
    for key, value, unit in (
        ("tolerance", tolerance, "m or rad"),
        ("position_tolerance", position_tolerance, "m"),
    ):
        if not (is_number(value) and math.isfinite(value) and value > 0):
            raise spec_error(
                path,
                f"[report] {key}",
                f"value {value!r} is out of range; allowed: a finite number > 0 ({unit})",
            )
    return tolerance, position_tolerance


def _recovery_band(rep: dict, path: str, gust: bool) -> float:
    """``recovery_band`` [m]: finite and > 0, and only for a reference with the
    gust-rejection indices (elsewhere it would change nothing)."""
    if "recovery_band" not in rep:
        return RECOVERY_BAND
    band = rep["recovery_band"]
    if not gust:
        raise spec_error(
            path,
            "[report] recovery_band",
            f"not read by this reference: the recovery time exists for "
            f"{', '.join(GUST_REFERENCES)}",
        )
    if not (is_number(band) and math.isfinite(band) and 0 < band <= 1e9):
        raise spec_error(
            path,
            "[report] recovery_band",
            f"value {band!r} is out of range; allowed: a finite number > 0 and <= 1e9 (m)",
        )
    return float(band)


def _replay(rep: dict, path: str) -> int:
    """``replay``: how many worst variants to replay, an integer 0 .. MAX_REPLAY."""
    replay = rep.get("replay", 0)
    if not isinstance(replay, int) or isinstance(replay, bool) or not 0 <= replay <= MAX_REPLAY:
        raise spec_error(
            path,
            "[report] replay",
            f"value {replay!r} is out of range; allowed: integer 0 .. {MAX_REPLAY}",
        )
    return replay


def _axes(rep: dict, varied: list[str], path: str) -> list[str]:
    """``axes``: varied keys (or static axes) the heatmaps are drawn over; default the
    first two varied."""
    axes = [
        a if a in STATIC_AXES else leaf_key(a, path, "[report] axes")
        for a in _string_list(rep.get("axes", varied[:2]), "axes", path)
    ]
    for a in axes:
        if a not in varied:
            raise spec_error(
                path,
                "[report] axes",
                f"{public_key(a)!r} is not varied; varied: "
                f"{', '.join(public_key(v) for v in varied)}",
            )
    return axes


def _string_list(value, name: str, path: str) -> list[str]:
    """``value`` if it is a list of strings; else a one-line error naming ``[report] name``."""
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise spec_error(path, f"[report] {name}", f"value {value!r} is not a list of strings")
    return value


#: The position axes' tracking indices (position references: the table's ``x.*``, ``y.*``).
POSITION_INDICES = ("ISE", "IAE", "ITSE", "ITAE", "MSE", "final_error")


def _check_indices(
    names: list[str],
    key: str,
    path: str,
    stability: bool = False,
    position: bool = False,
    step: bool = False,
    gust: bool = False,
) -> None:
    """Every name must be a result column of an index: ``<channel>.<index>`` or ``peak_rpm``
    (with ``stability``, a (3.4) column such as ``z.cond_holds``; with ``position``, an x or
    y index such as ``x.ITAE``, or ``tilt_limited_time``; with ``gust``,
    ``pos.peak_deviation`` or ``pos.recovery_time``)."""
    from jaxquad.metrics.indices import INDEX_NAMES
    from jaxquad.physics.state import CHANNELS

    index_cols = {f"{c}.{n}" for c in CHANNELS for n in INDEX_NAMES} | {"peak_rpm"}
    if step:
        from jaxquad.references.step_response import STEP_INDICES

        index_cols |= {f"{c}.{n}" for c in CHANNELS for n in STEP_INDICES}
    if gust:
        index_cols |= {f"{GUST}.{n}" for n in GUST_INDICES}
    if position:
        index_cols |= {f"{a}.{n}" for a in ("x", "y") for n in POSITION_INDICES}
        index_cols |= {"tilt_limited_time"}
    if stability:
        index_cols |= {f"{c}.{n}" for c in CHANNELS for n in STABILITY_COLUMNS}
    for name in names:
        if name not in index_cols:
            raise spec_error(
                path,
                f"[report] {key}",
                f"unknown index {name!r}; allowed: <channel>.<index>, "
                "e.g. z.ISE, phi.ITAE, peak_rpm"
                + (", z.cond_holds, z.lambda_margin" if stability else ""),
            )
