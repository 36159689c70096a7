"""What a rollout returns: :class:`Result` (indices, failure, final state) and the optional
:class:`Trajectory`, with the table and JSON layouts they are written in."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from jaxquad.metrics import indices as ix
from jaxquad.physics.state import CHANNELS, Channels, Rotors, State
from jaxquad.references.gust_rejection import CHANNEL as GUST
from jaxquad.references.gust_rejection import GustIndices
from jaxquad.references.paths import Path
from jaxquad.sim.failure import message as failure_message


class Trajectory(NamedTuple):
    """Samples at every ``record_every``-th control instant; leaves have shape (n_rec,).

    t [s]; s: state; r: reference; u: input the plant received over the following plant
    step; sigma: sliding variables; w: rotor speeds over that step [rad/s].
    """

    t: float
    s: State
    r: Channels
    u: Channels
    sigma: Channels
    w: Rotors
    path: Path | None = None  # position references: the path p_ref(t) [m]

    def to_frame(self):
        """The time series as a pandas DataFrame, one row per recorded sample: ``t``, the
        state (``x`` .. ``dpsi``), ``r.<ch>``, ``u.<ch>``, ``sigma.<ch>``, rotor speeds
        ``w1`` .. ``w4`` and, for position references, ``path.x`` .. ``path.z``."""
        import pandas as pd

        cols = {"t": np.asarray(self.t)}
        cols |= {k: np.asarray(v) for k, v in self.s._asdict().items()}
        for group in ("r", "u", "sigma"):
            cols |= {
                f"{group}.{k}": np.asarray(v) for k, v in getattr(self, group)._asdict().items()
            }
        cols |= {k: np.asarray(v) for k, v in self.w._asdict().items()}
        if self.path is not None:
            cols |= {f"path.{k}": np.asarray(v) for k, v in self.path._asdict().items()}
        return pd.DataFrame(cols)


class Result(NamedTuple):
    """What a rollout returns (leaves scalar for one vehicle, ``(N,)`` for a batch).

    Attributes:
        metrics: a :class:`~jaxquad.metrics.indices.ChannelIndices` per channel (z, phi, theta, psi).
        peak_rpm: peak rotor speed [rpm]. diverged: failure flag. t_diverged: time [s] of
        failure (NaN if none). reason: failure code (:class:`~jaxquad.sim.failure.Reason`);
        nonfinite: what went non-finite, for that reason (:mod:`jaxquad.sim.failure`).
        final_error: r(T) - y(T) per channel [m, rad]. final_state: state at T (or frozen at
        failure; the last finite state for a non-finite failure). trajectory:
        :class:`Trajectory` or None. Position references also: position_metrics (x, y
        indices), tilt_limited and its time, position_error (x, y, z) p_ref - p at the end
        [m], within (x, y, z): the last time [s] each axis's error was within
        ``Settings.position_tolerance`` (0 if it never was). Step references also:
        step_response, per channel the overshoot [%], rise_time and settling_time [s] of
        :mod:`jaxquad.references.step_response` (NaN for a channel without a step).
        ``hold`` also: gust_rejection, the peak deviation [m], recovery time [s] and gust
        start t_gust [s] of :mod:`jaxquad.references.gust_rejection` (NaN recovery time: not
        recovered). final_rotors: the rotor speeds at the end [rad/s] (in ``--json``, not in
        the tables). varied: set by :func:`~jaxquad.sim.batch.simulate_batch`, the values
        of the leaves it varied (``{dotted key: (N,) array}``; :meth:`to_frame`'s first
        columns); None for one vehicle.
    """

    metrics: Channels
    peak_rpm: float
    diverged: bool
    t_diverged: float
    reason: int
    final_error: Channels
    final_state: State
    trajectory: Trajectory | None = None
    nonfinite: int = 0  # mask of what went non-finite (jaxquad.sim.failure)
    stability: Channels | None = None
    position_metrics: tuple | None = None  # (x, y) ChannelIndices for position references
    tilt_limited: bool | None = None  # the angle set-points hit the tilt limit
    tilt_limited_time: float | None = None  # for this long [s]
    position_error: tuple | None = None  # (x, y, z) p_ref - p at the end [m]
    within: tuple | None = None  # (x, y, z) last time [s] each was within the tolerance
    step_response: Channels | None = None  # step references: StepIndices per channel
    gust_rejection: GustIndices | None = None  # hold: peak deviation, recovery time, t_gust
    final_rotors: Rotors | None = None  # rotor speeds at T (or frozen at failure) [rad/s]
    varied: dict | None = None  # simulate_batch: {dotted key: (N,) values} it varied

    def stability_columns(self, gains, q: float = 0.5) -> dict[str, np.ndarray]:
        """Condition (3.4) per channel: ``z.cond_holds``, ``z.C``, ``z.lambda_margin``, ...

        Args:
            gains: the :class:`~jaxquad.physics.params.Gains` the run used (leaves scalar or (N,)).
            q: the q used where U_M is infinite.
        """
        from jaxquad.stability.a_posteriori import condition

        out = {}
        for ch in CHANNELS:
            a = getattr(self.stability, ch)
            g = getattr(gains, ch)
            cond = condition(
                a.max_dh, a.max_dk, a.max_h_over_k, a.min_k, a.max_k, g.lam, g.alpha, g.u_max, q
            )
            out[f"{ch}.cond_holds"] = cond.pop("holds")
            for k, v in cond.items():
                out[f"{ch}.{k}"] = v
        return out

    def to_dict(self, tolerance: float | None = None, position_tolerance: float = 0.5) -> dict:
        """The ``--json`` layout: plain Python numbers (one vehicle only), with the verdict
        of :func:`jaxquad.sim.convergence.outcome_columns`: ``outcome``, ``converged``,
        ``lost`` (the axis, or None) and ``t_lost`` [s] (None when not lost).

        Args:
            tolerance: final channel error [m, rad] of a converged flight (None: the
                default :data:`jaxquad.sim.convergence.TOLERANCE`). position_tolerance:
                final position error [m] (position references).
        """
        from jaxquad.sim.convergence import TOLERANCE, outcome_columns

        verdict = outcome_columns(
            self.columns(), TOLERANCE if tolerance is None else tolerance, position_tolerance
        )
        lost = np.asarray(verdict["lost"]).reshape(-1)[0]
        t_lost = float(np.asarray(verdict["t_lost"]).reshape(-1)[0])
        metrics = {
            ch: {name: float(getattr(getattr(self.metrics, ch), name)) for name in ix.INDEX_NAMES}
            for ch in CHANNELS
        }
        if self.step_response is not None:
            for ch in CHANNELS:
                step = getattr(self.step_response, ch)
                metrics[ch] |= {name: float(v) for name, v in step._asdict().items()}
        if self.gust_rejection is not None:
            metrics[GUST] = {k: float(v) for k, v in self.gust_rejection._asdict().items()}
        t_div = float(self.t_diverged)
        return {
            "metrics": metrics,
            "peak_rpm": float(self.peak_rpm),
            "diverged": bool(self.diverged),
            "t_diverged": None if math.isnan(t_div) else t_div,
            "reason": failure_message(int(self.reason), int(self.nonfinite)),
            "outcome": str(np.asarray(verdict["outcome"]).reshape(-1)[0]),
            "converged": bool(np.asarray(verdict["converged"]).reshape(-1)[0]),
            "lost": None if lost is None else str(lost),
            "t_lost": None if math.isnan(t_lost) else t_lost,
            "final_error": {ch: float(getattr(self.final_error, ch)) for ch in CHANNELS},
            **self._position_dict(),
            **(
                {}
                if self.final_rotors is None
                else {
                    "final_rotor_speed": {
                        k: float(v) for k, v in self.final_rotors._asdict().items()
                    }
                }
            ),
        }

    def _position_dict(self) -> dict:
        if self.position_metrics is None:
            return {}
        return {
            "position_metrics": {
                ax: {
                    name: float(getattr(m, name))
                    for name in ix.INDEX_NAMES
                    if name not in ("effort", "peak_u", "chattering", "chatter_hz")
                }
                for ax, m in zip(("x", "y"), self.position_metrics)
            },
            "tilt_limited": bool(self.tilt_limited),
            "tilt_limited_time": float(self.tilt_limited_time),
            "position_error": {ax: float(v) for ax, v in zip(("x", "y", "z"), self.position_error)},
            "within": {ax: float(v) for ax, v in zip(("x", "y", "z"), self.within)},
        }

    def to_frame(
        self,
        varied: dict | None = None,
        tolerance: float | None = None,
        position_tolerance: float = 0.5,
    ):
        """The result as a pandas DataFrame, one row per variant (one row for one vehicle):
        the varied leaves' values first (public dotted keys, e.g. ``plant.m``), then the
        columns of :meth:`columns` (``z.ISE``, ..., ``diverged``, ``t_diverged``, ``reason``
        as the failure's code) and the outcome columns ``outcome``, ``converged``, ``lost``,
        ``t_lost`` of :func:`jaxquad.sim.convergence.outcome_columns`.

        Args:
            varied: ``{dotted key: (N,) values}`` the batch varied (None: the ones
                :func:`jaxquad.sim.batch.simulate_batch` recorded on the result, if any).
            tolerance, position_tolerance: as :meth:`to_dict`.
        """
        import pandas as pd

        from jaxquad.physics.param_base import public_name
        from jaxquad.sim.convergence import TOLERANCE, outcome_columns

        cols = {k: np.atleast_1d(np.asarray(v)) for k, v in self.columns().items()}
        varied = self.varied if varied is None else varied
        values = {public_name(k): np.atleast_1d(np.asarray(v)) for k, v in (varied or {}).items()}
        n = max(len(v) for v in [*cols.values(), *values.values()])
        frame = pd.DataFrame({k: np.broadcast_to(v, (n,)) for k, v in {**values, **cols}.items()})
        tol = TOLERANCE if tolerance is None else tolerance
        for name, v in outcome_columns(frame, tol, position_tolerance).items():
            frame[name] = v
        return frame

    def columns(self) -> dict[str, np.ndarray]:
        """Flat table columns: ``z.ISE``, ``phi.IAE``, ..., ``peak_rpm``, ``diverged``, ...
        (``hold``: ``pos.peak_deviation``, ``pos.recovery_time``, ``pos.t_gust``)."""
        out = {}
        for ch in CHANNELS:
            m = getattr(self.metrics, ch)
            for name in ix.INDEX_NAMES:
                out[f"{ch}.{name}"] = np.asarray(getattr(m, name))
        if self.step_response is not None:
            for ch in CHANNELS:
                for name, v in getattr(self.step_response, ch)._asdict().items():
                    out[f"{ch}.{name}"] = np.asarray(v)
        if self.gust_rejection is not None:
            for name, v in self.gust_rejection._asdict().items():
                out[f"{GUST}.{name}"] = np.asarray(v)
        out["peak_rpm"] = np.asarray(self.peak_rpm)
        out["diverged"] = np.asarray(self.diverged)
        out["t_diverged"] = np.asarray(self.t_diverged)
        out["reason"] = np.asarray(self.reason)
        out["nonfinite"] = np.asarray(self.nonfinite)
        for ch in CHANNELS:
            out[f"{ch}.final_error"] = np.asarray(getattr(self.final_error, ch))
        if self.position_metrics is not None:
            for ax, m in zip(("x", "y"), self.position_metrics):
                for name in ("ISE", "IAE", "ITSE", "ITAE", "MSE"):
                    out[f"{ax}.{name}"] = np.asarray(getattr(m, name))
            out["tilt_limited"] = np.asarray(self.tilt_limited)
            out["tilt_limited_time"] = np.asarray(self.tilt_limited_time)
            for ax, e, t in zip(("x", "y", "z"), self.position_error, self.within):
                if ax != "z":  # z.final_error is the altitude channel's, the same error
                    out[f"{ax}.final_error"] = np.asarray(e)
                out[f"{ax}.t_within"] = np.asarray(t)
        return out
