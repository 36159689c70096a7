"""The per-plant values compare's verdicts pair (:mod:`jaxquad.reports.compare_verdicts`).

Every flight of ``jaxquad compare`` flies the same plants (the population's ``sample``
numbers) at every sample time, so two flights at one sample time are compared plant by
plant: :func:`jaxquad.paired.paired_ratio` of the statistic the verdict uses, over the
plants. A diverged flight's indices count as inf (the worst cost; :func:`jaxquad.paired.ratio`
handles inf), so no NaN reaches the bootstrap; a flight is a failure when it did not converge
(:func:`jaxquad.sim.convergence.outcome_columns`: diverged, lost or unsettled).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from jaxquad import paired
from jaxquad.physics.state import CHANNELS
from jaxquad.sim.convergence import TOLERANCE, outcome_columns

#: Bootstrap resamples of compare's intervals: 1999 percentile resamples keep a 95 %
#: interval's ends to about 1 % of its width, and the report's few dozen intervals over
#: 10_000 plants x 4 channels within two minutes (9999, paired.py's default, take ten).
RESAMPLES = 1999


def summed_median(x, axis=-1):
    """The sum over the channels (axis 0) of each channel's median over the plants: the
    statistic of "summed medians" (x of shape (C, ..., n))."""
    return np.median(np.asarray(x), axis=axis).sum(axis=0)


def quantile(q: float):
    """The ``q`` quantile over the plants (axis ``axis``) with numpy's linear interpolation,
    where an infinite value (a diverged flight's cost) may sit on either side:
    :func:`jaxquad.paired.quantile` interpolates two infinite neighbours to NaN (inf - inf),
    this gives inf (and the lower neighbour when the quantile falls on it exactly)."""

    def f(x, axis=-1):
        x = np.asarray(x)
        lo = np.quantile(x, q, axis=axis, method="lower")
        hi = np.quantile(x, q, axis=axis, method="higher")
        g = q * (x.shape[axis] - 1) % 1.0
        if g == 0:
            return lo
        with np.errstate(invalid="ignore"):
            return np.where(lo == hi, lo, lo + (hi - lo) * g)

    return f


class Plants:
    """The per-plant values of every (flight, sample time) of a comparison's table.

    Args:
        df: ``results.parquet``'s rows: ``flight``, ``settings.dt_ctrl``, ``sample`` (the
            plant), ``diverged`` and the indices.
        tolerance, position_tolerance: the population's ``[report]`` tolerances [m, rad],
            m (what "converged" means, as the summary counts it).
        channels: the channels a cost sums (:meth:`cost`): the tuned ones, so that no
            verdict rests on a channel the tuning left at its defaults.
    """

    def __init__(
        self,
        df: pd.DataFrame,
        tolerance: float = TOLERANCE,
        position_tolerance: float = 0.5,
        channels: tuple[str, ...] = tuple(CHANNELS),
    ):
        unknown = [ch for ch in channels if ch not in CHANNELS]
        if unknown or not channels:
            raise ValueError(f"channels {channels!r}: allowed a non-empty subset of {CHANNELS}")
        self.df = df
        self.tolerance = tolerance
        self.position_tolerance = position_tolerance
        self.channels = tuple(channels)
        self._groups = {}
        for (flight, dt), g in df.groupby(["flight", "settings.dt_ctrl"], sort=False):
            key = (flight, round(1e3 * float(dt), 9))
            self._groups[key] = g.sort_values("sample", kind="stable")

    def flights(self) -> list[str]:
        """The flights of the table, in its order."""
        return list(dict.fromkeys(f for f, _ in self._groups))

    def sample_times(self, flight: str) -> list[float]:
        """The sample times [ms] ``flight`` was flown at, ascending."""
        return sorted(dt for f, dt in self._groups if f == flight)

    def sizes(self) -> list[int]:
        """The distinct numbers of plants of the (flight, sample time) groups."""
        return sorted({len(g) for g in self._groups.values()})

    def median(self, flight: str, dt_ms: float, column: str) -> float:
        """The median of ``column`` over the flights that did not diverge (NaN if none)."""
        g = self._group(flight, dt_ms)
        return float(g.loc[~g["diverged"].astype(bool), column].median())

    def has(self, flight: str, dt_ms: float) -> bool:
        """Whether ``flight`` was flown at the sample time ``dt_ms`` [ms]."""
        return (flight, round(float(dt_ms), 9)) in self._groups

    def _group(self, flight: str, dt_ms: float) -> pd.DataFrame:
        return self._groups[(flight, round(float(dt_ms), 9))]

    def samples(self, flight: str, dt_ms: float) -> np.ndarray:
        """The plants' ``sample`` numbers of a flight, in the order every value is given."""
        return self._group(flight, dt_ms)["sample"].to_numpy()

    def cost(self, flight: str, dt_ms: float, index: str, summed: bool = False) -> np.ndarray:
        """Per-plant ``<ch>.<index>`` of every channel of :attr:`channels`, (C, n) (in their
        order), or (n,) summed over them when ``summed``; inf where the flight diverged or
        the index is not finite."""
        g = self._group(flight, dt_ms)
        x = np.stack([g[f"{ch}.{index}"].to_numpy(float) for ch in self.channels])
        x = np.where(g["diverged"].to_numpy(bool) | ~np.isfinite(x), np.inf, x)
        return x.sum(axis=0) if summed else x

    def objective(self, flight: str, dt_ms: float, weights: dict, horizon: float) -> np.ndarray:
        """Per-plant J = sum_ch sum_term w[ch][term] * ``<ch>.<term>`` of the tuning's
        ``[objective]`` weights (:func:`jaxquad.tuning.objective.weighted_indices`: a NaN
        step-response or gust-rejection time, never reached, counts as ``horizon`` [s]),
        (n,); inf where the flight diverged or a weighted index is not finite (the tuner
        adds its diverged penalty instead: the table holds no index of a diverged flight)."""
        from jaxquad.references import gust_rejection as gust
        from jaxquad.references.step_response import STEP_INDICES

        g = self._group(flight, dt_ms)
        total = np.zeros(len(g))
        for ch, terms in weights.items():
            for term, w in terms.items():
                if w == 0:  # an index that does not count, even where not finite
                    continue
                v = g[f"{ch}.{term}"].to_numpy(float)
                if ch == gust.CHANNEL or term in STEP_INDICES:
                    v = np.where(np.isnan(v), horizon, v)
                total = total + w * v
        bad = g["diverged"].to_numpy(bool) | ~np.isfinite(total)
        return np.where(bad, np.inf, total)

    def not_converged(self, flight: str, dt_ms: float) -> np.ndarray:
        """Per-plant 1.0 where the flight did not converge (diverged, lost or unsettled),
        else 0.0, (n,)."""
        g = self._group(flight, dt_ms)
        out = outcome_columns(g, self.tolerance, self.position_tolerance)
        return (~np.asarray(out["converged"], bool)).astype(float)

    def diverged(self, flight: str, dt_ms: float) -> np.ndarray:
        """Per-plant 1.0 where the flight diverged, else 0.0, (n,)."""
        return self._group(flight, dt_ms)["diverged"].to_numpy(bool).astype(float)

    def pair(
        self,
        candidate: str,
        reference: str,
        dt_ms: float,
        values,
        statistic,
        name: str,
    ) -> paired.Paired:
        """``paired_ratio`` of ``statistic`` between two flights at one sample time, over
        their common plants; ``values(flight, dt_ms)`` gives a flight's per-plant values.
        The two flights must have flown the same plants."""
        a, b = self.samples(candidate, dt_ms), self.samples(reference, dt_ms)
        if not np.array_equal(a, b):
            raise ValueError(f"{candidate} and {reference} at {dt_ms:g} ms: not the same plants")
        return paired.paired_ratio(
            values(candidate, dt_ms),
            values(reference, dt_ms),
            statistic,
            name,
            baseline=reference,
            resamples=RESAMPLES,
        )


def row(p: paired.Paired, candidate: str, verdict_id: str, dt_ms: float) -> dict:
    """One row of ``verdicts.json``: :meth:`Paired.as_dict` with the candidate, the claim
    (``a``, ``b``, ``c``), the sample time [ms] and the number of plants."""
    return {
        **p.as_dict(),
        "candidate": candidate,
        "verdict_id": verdict_id,
        "dt_ctrl_ms": float(dt_ms),
        "plants": p.plants,
    }


def ci(p: paired.Paired) -> str:
    """``0.12 (95 % CI 0.11-0.13 over 10000 plants): better`` (:meth:`Paired.text`)."""
    return p.text().removeprefix("ratio ")
