"""Did a flight converge? The one judgement every command and report uses.

A flight is *diverged* when it failed (:mod:`jaxquad.sim.failure`); otherwise it *converged*
when every channel's |final error| is below ``tolerance`` [m, rad] and, for position
references, every axis's final position error |p_ref - p| is below ``position_tolerance``
[m]. A position flight that ends outside the position tolerance is *lost*: the axis that
left it for good first (the earliest of the axes' last times within it) and that time.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from jaxquad.physics.state import CHANNELS

AXES = ("x", "y", "z")
#: ``[report] tolerance`` / ``--tolerance``: final channel error [m, rad] of a converged flight.
TOLERANCE = 0.05


def position_columns(columns: Mapping) -> bool:
    """Whether the table (or one flight's columns) is of a position reference."""
    return "x.t_within" in columns


def position_error(columns: Mapping, axis: str) -> np.ndarray:
    """Final p_ref - p of ``axis`` [m] (z's is the altitude channel's final error)."""
    return np.asarray(columns[f"{axis}.final_error"], float)


def judge(columns: Mapping, tolerance: float = TOLERANCE, position_tolerance: float = 0.5):
    """Converged, lost axis and time lost of every flight.

    Args:
        columns: table columns (a DataFrame, or :meth:`Result.columns` of one flight):
            ``diverged``, ``<ch>.final_error`` and, for position references,
            ``x.final_error``, ``y.final_error`` and ``<axis>.t_within``.
        tolerance: final channel error [m, rad]. position_tolerance: final position error [m].

    Returns:
        dict of arrays, one entry per flight: ``converged`` (bool), ``lost`` (``"x"``,
        ``"y"``, ``"z"`` or ``""``: not lost or not a position reference) and ``t_lost``
        [s] (NaN when not lost).
    """
    diverged = np.asarray(columns["diverged"], bool)
    ok = ~diverged
    for ch in CHANNELS:
        ok &= np.abs(np.asarray(columns[f"{ch}.final_error"], float)) < tolerance
    lost = np.full(diverged.shape, "", dtype=object)
    t_lost = np.full(diverged.shape, np.nan)
    if position_columns(columns):
        outside = np.stack([np.abs(position_error(columns, a)) >= position_tolerance for a in AXES])
        within = np.stack([np.asarray(columns[f"{a}.t_within"], float) for a in AXES])
        first = np.argmin(np.where(outside, within, np.inf), axis=0)
        is_lost = outside.any(axis=0) & ~diverged
        lost[is_lost] = np.asarray(AXES, dtype=object)[first[is_lost]]
        t_lost[is_lost] = np.take_along_axis(within, first[None], axis=0)[0][is_lost]
        ok &= ~outside.any(axis=0)
    return {"converged": ok, "lost": lost, "t_lost": t_lost}


#: Every flight ends as exactly one of these (the ``outcome`` column of every table).
OUTCOMES = ("converged", "diverged", "lost", "unsettled")


def over_tolerance(final_error: Mapping, tolerance: float = TOLERANCE) -> str:
    """The channels whose |final error| is at or above ``tolerance`` (NaN counts as over),
    each with its final error, e.g. ``theta final error 1.08, psi final error -0.083``
    ("" when none is): what an unsettled flight's verdict names."""
    return ", ".join(
        f"{ch} final error {e:.3g}" for ch, e in final_error.items() if not abs(e) < tolerance
    )


def outcome_columns(
    columns: Mapping, tolerance: float = TOLERANCE, position_tolerance: float = 0.5
) -> dict[str, np.ndarray]:
    """The four outcome columns every table jaxquad writes carries, one entry per flight.

    Args: as :func:`judge`.

    Returns:
        dict of arrays: ``outcome`` (one of :data:`OUTCOMES`), ``converged`` (bool),
        ``lost`` (the axis that left the position tolerance first, ``"x"``, ``"y"`` or
        ``"z"``, or None: not lost, or not a position reference) and ``t_lost`` [s] (the
        last time that axis was within it; NaN when not lost). Their counts are the
        counts of :func:`outcomes` at the same tolerances.
    """
    verdict = judge(columns, tolerance, position_tolerance)
    diverged = np.asarray(columns["diverged"], bool)
    lost = verdict["lost"] != ""
    outcome = np.where(
        diverged,
        "diverged",
        np.where(lost, "lost", np.where(verdict["converged"], "converged", "unsettled")),
    ).astype(object)
    axis = verdict["lost"].copy()
    axis[~lost] = None
    return {
        "outcome": outcome,
        "converged": verdict["converged"],
        "lost": axis,
        "t_lost": verdict["t_lost"],
    }


def outcomes(
    columns: Mapping,
    tolerance: float = TOLERANCE,
    position_tolerance: float = 0.5,
    T: float | None = None,
) -> dict:
    """How a set of flights ended, counted: every flight is exactly one of diverged, lost
    (position references only), converged, or *unsettled* (flew to the end, no position
    left, but a channel's |final error| not below ``tolerance``).

    Args:
        columns: as :func:`judge`; with ``tilt_limited`` and ``tilt_limited_time`` [s] (position
            references) the tilt-limited shares are counted too.
        T: flight time [s], for the share of time spent tilt-limited.

    Returns:
        dict: ``n``, ``diverged``, ``lost``, ``converged``, ``unsettled`` (counts),
        ``lost_axis`` (axis -> count), ``position`` (bool), and when the columns have them
        ``tilt_limited`` (count of flights) and ``tilt_limited_time_share`` (mean share of T).
    """
    verdict = judge(columns, tolerance, position_tolerance)
    diverged = np.asarray(columns["diverged"], bool)
    n = int(diverged.size)
    lost = verdict["lost"] != ""
    out = {
        "n": n,
        "diverged": int(diverged.sum()),
        "lost": int(lost.sum()),
        "converged": int(verdict["converged"].sum()),
        "lost_axis": {a: int(np.sum(verdict["lost"] == a)) for a in AXES},
        "position": position_columns(columns),
    }
    out["unsettled"] = n - out["diverged"] - out["lost"] - out["converged"]
    if "tilt_limited" in columns:
        out["tilt_limited"] = int(np.asarray(columns["tilt_limited"], bool).sum())
        if T is not None and n:
            share = np.asarray(columns["tilt_limited_time"], float) / T
            out["tilt_limited_time_share"] = float(np.mean(share))
    return out
