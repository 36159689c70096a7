"""What the plants cannot pin down about the tuned gains: the gains whose tuned value lies at
an edge of the search box (the optimum may lie outside it) and the gains whose 1-D scan
across the box, the other gains held at the tuned point, barely moves the robust objective
(flat: these plants do not determine them).

The box is the one every search draws from: gain i in [g0_i / box, g0_i * box] around the
spec's initial gains g0 (``random_search_box``). :func:`scan` flies every scan point of every
gain as ONE batched true-law evaluation (G gains x :data:`POINTS` points, plus the tuned
point, as rows of gain sets x plants, :func:`~jaxquad.tuning.objective.evaluate_per_plant`)
on the plants given (the held-out ones), and returns a :class:`Scan` (data) with both
judgements (:func:`at_edge`, :func:`flat`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from jaxquad import portable
from jaxquad.spec.tune import TuneSpec
from jaxquad.spec.values import public_key
from jaxquad.tuning.objective import evaluate_per_plant, initial_log_gains, robust_statistic

#: Scan points per gain, log-spaced across its box, both edges included (odd: the box's
#: centre, the initial gain, is one of them).
POINTS = 9
#: A tuned gain this close to an edge, as a share of the box's width in log space, is at
#: the edge: |log g - log edge| <= EDGE * |log hi - log lo|.
EDGE = 0.02
#: A gain whose scan moves the objective by less than this share of its tuned value is flat.
FLAT = 0.01


@dataclass(frozen=True)
class Scan:
    """The 1-D scans of every tuned gain at the tuned point (:func:`scan`).

    Attributes:
        keys: public keys of the tuned gains (G).
        tuned: (G,) the tuned gains.
        lo, hi: (G,) the box's edges of each gain.
        grid: (G, P) the scan's gain values per gain (log-spaced, lo and hi included).
        objective: (G, P) the robust objective with gain i at grid[i, p], the others tuned.
        tuned_objective: the robust objective at the tuned point (same plants, same batch).
        change: (G,) max over the scan of |objective - tuned_objective| / tuned_objective.
        edge: the keys of the gains at (or beyond) an edge of the box (:func:`at_edge`).
        flat: the keys of the gains whose change is below :data:`FLAT` (:func:`flat`).
        plants: the plants every point flew; statistic: the robust statistic's name.
    """

    keys: list
    tuned: list
    lo: list
    hi: list
    grid: list
    objective: list
    tuned_objective: float
    change: list
    edge: list
    flat: list
    plants: int
    statistic: str

    def as_dict(self) -> dict:
        """The scan as JSON data (``tuning.json``'s ``comparison.sensitivity``)."""
        return dict(self.__dict__)


def box(spec: TuneSpec) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi): the (G,) edges of the search box of every tuned gain."""
    g0 = portable.exp(initial_log_gains(spec))
    b = spec.options.random_search_box
    return g0 / b, g0 * b


def scan_sets(tuned, lo, hi, points: int = POINTS) -> tuple[np.ndarray, np.ndarray]:
    """The gain sets of the scans: row 0 the tuned point, then for each gain i its ``points``
    values log-spaced over [lo_i, hi_i] with the other gains tuned (gain major). Returns the
    (1 + G * points, G) sets and the (G, points) grid."""
    tuned = np.asarray(tuned, dtype=float)
    G = len(tuned)
    grid = np.exp(np.linspace(np.log(lo), np.log(hi), points, axis=1))  # (G, points)
    sets = np.repeat(tuned[None], 1 + G * points, axis=0)
    for i in range(G):
        sets[1 + i * points : 1 + (i + 1) * points, i] = grid[i]
    return sets, grid


def at_edge(tuned, lo, hi, share: float = EDGE) -> np.ndarray:
    """(G,) whether each tuned gain is within ``share`` of the box's width (log space) of
    either edge, or outside the box."""
    lg, llo, lhi = (np.log(np.asarray(v, dtype=float)) for v in (tuned, lo, hi))
    tol = share * np.abs(lhi - llo)
    return (np.abs(lg - llo) <= tol) | (np.abs(lg - lhi) <= tol) | (lg < llo) | (lg > lhi)


def changes(objective, tuned_objective: float) -> np.ndarray:
    """(G,) max over each gain's scan of |objective - tuned_objective| / tuned_objective (inf
    where a point is not finite or the tuned objective is 0 and a point is not)."""
    obj = np.asarray(objective, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        d = np.abs(obj - tuned_objective)
        rel = np.where(d == 0, 0.0, d / abs(tuned_objective))
    rel = np.where(np.isfinite(obj), rel, np.inf)
    return rel.max(axis=1)


def flat(change, share: float = FLAT) -> np.ndarray:
    """(G,) whether each gain's scan moved the objective by less than ``share``."""
    return np.asarray(change) < share


def judged(spec: TuneSpec, tuned, grid, objective, tuned_objective: float, plants: int) -> Scan:
    """The :class:`Scan` of given scan values (what :func:`scan` flew, or hand-made data)."""
    lo, hi = box(spec)
    keys = [public_key(k) for k in spec.keys]
    change = changes(objective, tuned_objective)
    edge = at_edge(tuned, lo, hi)
    o = spec.options
    name = "mean" if o.statistic == "mean" else f"cvar {o.cvar_level:g}"
    return Scan(
        keys=keys,
        tuned=[float(g) for g in tuned],
        lo=lo.tolist(),
        hi=hi.tolist(),
        grid=np.asarray(grid, dtype=float).tolist(),
        objective=np.asarray(objective, dtype=float).tolist(),
        tuned_objective=float(tuned_objective),
        change=[float(c) if math.isfinite(c) else math.inf for c in change],
        edge=[k for k, e in zip(keys, edge) if e],
        flat=[k for k, f in zip(keys, flat(change)) if f],
        plants=int(plants),
        statistic=name,
    )


def scan(spec: TuneSpec, tuned, plants: dict, devices: int | None = None) -> Scan:
    """Every gain's 1-D scan across its box at ``tuned`` (the other gains held there), true
    law, on ``plants`` (dotted key -> (n,)): one batched evaluation of 1 + G x
    :data:`POINTS` gain sets x n plants, split over ``devices`` (None: all)."""
    lo, hi = box(spec)
    sets, grid = scan_sets(tuned, lo, hi)
    per = evaluate_per_plant(spec, sets, plants, devices=devices)
    o = spec.options
    values = np.array(
        [float(robust_statistic(jnp.asarray(row), o.statistic, o.cvar_level)) for row in per]
    )
    n = per.shape[1]
    return judged(spec, tuned, grid, values[1:].reshape(grid.shape), float(values[0]), n)
