"""The paired comparisons of a tuning's held-out gain sets: every set flew the same held-out
plants (the same noise and wind keys per plant), so the tuned gains are compared with each
other set plant by plant (:func:`jaxquad.paired.paired_ratio`): the ratio tuned / other of
the tuning's robust statistic, its 95 % bootstrap interval over the plants and its verdict.

:func:`statistic` mirrors :func:`jaxquad.tuning.objective.robust_statistic` (the mean, or
CVaR at ``cvar_level`` over the worst ceil((1 - level) n) plants), so a pair's point ratio
is the ratio of the two held-out objectives the summary reports.
"""

from __future__ import annotations

import numpy as np

from jaxquad import paired
from jaxquad.paired import Paired
from jaxquad.spec.tune import TuneSpec
from jaxquad.spec.tune_options import Statistic

#: The row of the tuned gains in a comparison's sets (row 0: the initial gains).
TUNED = 1


def statistic(spec: TuneSpec) -> tuple[paired.Statistic, str]:
    """The tuning's robust statistic as a :mod:`jaxquad.paired` statistic, and its name
    (``"mean"`` or ``"cvar 0.8"``)."""
    o = spec.options
    if o.statistic == Statistic.MEAN:
        return paired.mean, "mean"
    return paired.cvar(o.cvar_level), f"cvar {o.cvar_level:g}"


def costs(per: np.ndarray) -> np.ndarray:
    """Per-plant J as a paired comparison takes it: a NaN cost (a flight with no defined
    index) counts as +inf, a failure, not a missing plant."""
    per = np.asarray(per, dtype=float)
    return np.where(np.isnan(per), np.inf, per)


def against_tuned(spec: TuneSpec, labels: list[str], per: np.ndarray) -> list[Paired]:
    """The tuned gains (row :data:`TUNED` of ``per``) against every other gain set, in
    ``labels`` order, with the tuning's statistic.

    Args:
        labels: the gain sets' labels (S of them); the pairs' ``baseline``.
        per: (S, n) per-plant J of every set on the same n held-out plants (true law).
    """
    f, name = statistic(spec)
    rows = costs(per)
    return [
        paired.paired_ratio(rows[TUNED], rows[j], f, name, baseline=labels[j])
        for j in range(len(labels))
        if j != TUNED
    ]


def lookup(pairs: list, label: str):
    """The pair (a :class:`Paired` or its ``as_dict()`` row) whose baseline is ``label``, or
    None."""
    for p in pairs:
        if (p.baseline if isinstance(p, Paired) else p["baseline"]) == label:
            return p
    return None


def from_row(row: dict, plants: int) -> Paired:
    """A :class:`Paired` back from its ``as_dict()`` row (``tuning.json``) and its plants."""
    lo, hi = row["ci95"]
    return Paired(
        row["baseline"],
        row["statistic"],
        float(row["ratio"]),
        (float(lo), float(hi)),
        row["verdict"],
        plants,
    )
