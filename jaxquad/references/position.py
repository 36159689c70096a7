"""Position references flown through the outer loop: a reference strategy
(:mod:`jaxquad.references.base`).

The inner references come from
:mod:`jaxquad.references.outer_loop` (the outer loop ``pd``, ``pid`` or ``st`` on position,
inversion, tilt limit, command filter); the carry holds the command filter and the outer
loop's integrals, the x and y tracking indices, the time spent at the
tilt limit and, for ``hold``, the gust-rejection indices
(:mod:`jaxquad.references.gust_rejection`); a run fails (``Reason.POSITION_ERROR``) when
|p_ref - p| exceeds ``max_position_error``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from jaxquad.metrics import indices as ix
from jaxquad.physics.params import Params
from jaxquad.physics.state import Channels, State
from jaxquad.references import gust_rejection, outer_loop
from jaxquad.references import paths as trajectory
from jaxquad.references.base import Sampled
from jaxquad.references.derivatives import with_derivatives as time_derivatives
from jaxquad.references.outer_loop import OuterState


class Axes(NamedTuple):
    """One scalar per position axis."""

    x: Any
    y: Any
    z: Any


class PositionCarry(NamedTuple):
    """What a position reference carries from sample to sample (scalar leaves)."""

    filter: OuterState  # command filter of the angle set-points, the outer loop's integrals
    x: ix.ChannelAccumulator  # tracking indices of the x position error
    y: ix.ChannelAccumulator  # ... and of y
    tilt_time: Any  # time with the tilt limit active [s]
    within: Axes  # per axis, the last time [s] its error was within the position tolerance
    gust: Any  # gust_rejection.GustAccumulator (hold), else ()


class StepReference(NamedTuple):
    """The path at a plant step's start time and the x, y errors of the state entering it."""

    path: trajectory.Path
    ex: Any
    ey: Any
    ez: Any


def _freeze(keep, new, old):
    return jax.tree.map(lambda a, b: jnp.where(keep, a, b), new, old)


def inner_references(
    kind: str,
    yaw: str,
    t,
    s: State,
    f: OuterState,
    params: Params,
    outer: str = "pd",
    rotor_limit: bool = True,
):
    """Inner-loop references from a position reference (:mod:`jaxquad.references.outer_loop`).

    A pure function of time, the (measured) state and the outer state, so the stability
    module can differentiate it along the flow.

    Args:
        outer: the outer loop (``Settings.outer``: ``pd``, ``pid`` or ``st``).
        rotor_limit: whether the thrust-limit check of the anti-windup is compiled
            (``Settings.rotor_limit``; off only where every w_max is inf).

    Returns:
        (r, dr, ddr) for the channels z, phi, theta, psi (ddr's phi and theta: the filter's
        acceleration); whether the tilt limit clipped the set-points; and the integrands
        (d I_x/dt, d I_y/dt) after anti-windup.
    """
    o = params.outer
    p, dp, ddp = trajectory.with_derivatives(kind, t, params.ref)
    if yaw == "path":
        psi_d, dpsi_d, ddpsi_d = _path_heading(kind, t, s, params)
    else:  # a constant heading: 0, or the reference's own (hold: ref.psi)
        psi_d = trajectory.constant_heading(kind, t, params.ref)
        dpsi_d = ddpsi_d = jnp.zeros_like(t)
    (ax, ay, az), integrands = outer_loop.commanded_acceleration(
        outer, p, dp, ddp, s, f, o, params.model
    )
    phi_raw, theta_raw, _ = outer_loop.inversion(ax, ay, az, psi_d, params.model.g)
    limited = (jnp.abs(phi_raw) > o.tilt_max) | (jnp.abs(theta_raw) > o.tilt_max)
    rates = (jnp.zeros_like(ax),) * 2
    if outer != "pd":
        saturated = limited
        if rotor_limit:
            saturated = saturated | outer_loop.thrust_limited(
                ax, ay, az, params.model, params.plant
            )
        rates = outer_loop.held_integrands(integrands, saturated)
    phi_d = jnp.clip(phi_raw, -o.tilt_max, o.tilt_max)
    theta_d = jnp.clip(theta_raw, -o.tilt_max, o.tilt_max)
    ddphi, ddtheta = outer_loop.filter_acceleration(f, phi_d, theta_d, o.wn, o.zeta)
    r = Channels(p.z, f.phi, f.theta, psi_d)
    dr = Channels(dp.z, f.dphi, f.dtheta, dpsi_d)
    ddr = Channels(ddp.z, ddphi, ddtheta, ddpsi_d)
    return r, dr, ddr, limited, rates


def _path_heading(kind: str, t, s: State, params: Params):
    """The path's heading atan2(dy, dx) and its first two time derivatives at t."""

    def heading(tt):
        _, v, _ = trajectory.with_derivatives(kind, tt, params.ref)
        return jnp.arctan2(v.y, v.x)

    psi_d, dpsi_d, ddpsi_d = time_derivatives(heading, t)
    # atan2 wraps at +/- pi: take the branch of the heading nearest the measured yaw, so the
    # yaw loop never sees a 2 pi jump
    psi_d = psi_d + 2.0 * jnp.pi * jnp.round(jax.lax.stop_gradient(s.psi - psi_d) / (2.0 * jnp.pi))
    return psi_d, dpsi_d, ddpsi_d


@dataclass(frozen=True)
class PositionReferences:
    """A position reference (``Settings.reference`` in ``paths.POSITION_REFERENCES``).

    Attributes:
        kind: the path's name. yaw: ``"constant"`` or ``"path"``. start: ``"trajectory"``
        or ``"rest"``. max_position_error: failure bound on |p_ref - p| [m].
        position_tolerance: the error [m] within which an axis counts as on its path.
        outer: the outer loop (:data:`~jaxquad.references.outer_loop.OUTER_LOOPS`).
        rotor_limit: compile the anti-windup's thrust-limit check (``Settings.rotor_limit``).
        dt: the plant step [s] (the recovery time's resolution). recovery_band: the band [m]
        of the recovery time (``hold``: :mod:`jaxquad.references.gust_rejection`).
    """

    kind: str
    yaw: str = "constant"
    start: str = "trajectory"
    max_position_error: float = 100.0
    position_tolerance: float = 0.5
    dt: float = 1e-3
    recovery_band: float = gust_rejection.RECOVERY_BAND
    outer: str = "pd"
    rotor_limit: bool = True

    @property
    def gust(self) -> bool:
        """Whether the flights carry the gust-rejection indices (static)."""
        return self.kind in gust_rejection.GUST_REFERENCES

    def init(self, params: Params, dtype) -> PositionCarry:
        zero = jnp.zeros((), dtype)
        acc = ix.init_channel(dtype)
        gust = gust_rejection.init_gust(params, dtype) if self.gust else ()
        return PositionCarry(
            OuterState(zero, zero, zero, zero, zero, zero),
            acc,
            acc,
            zero,
            Axes(zero, zero, zero),
            gust,
        )

    def initial_state(self, s0: State, params: Params) -> State:
        """``Params.init``, plus the path's start and velocity unless ``start = "rest"``
        (and, under ``yaw = "constant"``, the reference's own heading: ``hold`` starts on its
        point, at rest, heading ``ref.psi``)."""
        if self.start == "rest":
            return s0
        t0 = jnp.zeros_like(s0.x)
        p, dp, _ = trajectory.with_derivatives(self.kind, t0, params.ref)
        psi = s0.psi
        if self.yaw == "constant" and self.kind in trajectory.HEADINGS:
            psi = psi + trajectory.constant_heading(self.kind, t0, params.ref)
        return s0._replace(
            x=s0.x + p.x, y=s0.y + p.y, z=s0.z + p.z, psi=psi, dx=s0.dx + dp.x, dy=s0.dy + dp.y,
            dz=s0.dz + dp.z,
        )  # fmt: skip

    def sample(self, t, seen: State, carry: PositionCarry, params: Params, dt) -> Sampled:
        """Inner references at sample time t from the measured state; ``pending`` holds the
        outer state (command filter, integrals) advanced by dt [s] and whether the tilt limit
        was active."""
        r, dr, ddr, limited, rates = inner_references(
            self.kind, self.yaw, t, seen, carry.filter, params, self.outer, self.rotor_limit
        )
        bound = outer_loop.integral_bound(self.outer, params.outer)
        filt = outer_loop.euler_step(carry.filter, ddr.phi, ddr.theta, rates, dt, bound)
        return Sampled(r, dr, ddr, (filt, limited, rates))

    def at_step(self, t, s: State, params: Params) -> StepReference:
        path = trajectory.POSITION_REFERENCES[self.kind](t, params.ref)
        return StepReference(path, path.x - s.x, path.y - s.y, path.z - s.z)

    def between_samples(self, t, r: Channels, step_ref: StepReference, params) -> Channels:
        """z follows the path between samples; the angle references are held."""
        return r._replace(z=step_ref.path.z)

    def track(self, carry: PositionCarry, step_ref: StepReference, t, dt, taken):
        zero = jnp.zeros_like(step_ref.ex)
        x = ix.update_channel(carry.x, step_ref.ex, zero, t, dt, taken)
        y = ix.update_channel(carry.y, step_ref.ey, zero, t, dt, taken)
        tol = self.position_tolerance
        within = Axes(
            *(
                jnp.where(taken & (jnp.abs(e) <= tol), t, last)
                for e, last in zip((step_ref.ex, step_ref.ey, step_ref.ez), carry.within)
            )
        )
        gust = carry.gust
        if self.gust:
            e = (step_ref.ex, step_ref.ey, step_ref.ez)
            gust = gust_rejection.update_gust(gust, *e, t, self.recovery_band, taken)
        return carry._replace(x=x, y=y, within=within, gust=gust)

    def violation(self, s: State, t, params: Params):
        """True where |p_ref(t) - p| exceeds the bound (``Reason.POSITION_ERROR``)."""
        path = trajectory.POSITION_REFERENCES[self.kind](t, params.ref)
        ex, ey, ez = path.x - s.x, path.y - s.y, path.z - s.z
        return ex * ex + ey * ey + ez * ez > self.max_position_error**2

    def settle(self, out: PositionCarry, before: PositionCarry, sampled: Sampled, keep, dt):
        """The filter advances, and the tilt-limit time grows, only while ``keep`` (the
        variant alive through the whole interval)."""
        filt, limited, _ = sampled.pending
        return out._replace(
            filter=_freeze(keep, filt, before.filter),
            tilt_time=out.tilt_time + jnp.where(keep & limited, dt, 0.0),
        )

    def finish(self, carry: PositionCarry, t_end, s: State, params: Params, T):
        """Channel references at t_end and the position fields of the Result."""
        f = carry.filter
        path = trajectory.POSITION_REFERENCES[self.kind](t_end, params.ref)
        psi_end = inner_references(
            self.kind, self.yaw, t_end, s, f, params, self.outer, self.rotor_limit
        )[0].psi
        extra = dict(
            position_metrics=(ix.finalize_channel(carry.x, T), ix.finalize_channel(carry.y, T)),
            tilt_limited=carry.tilt_time > 0,
            tilt_limited_time=carry.tilt_time,
            position_error=Axes(path.x - s.x, path.y - s.y, path.z - s.z),
            within=carry.within,
        )
        if self.gust:
            flew = t_end >= T - 0.5 * self.dt
            extra["gust_rejection"] = gust_rejection.finish_gust(
                carry.gust, self.dt, T - self.dt, flew
            )
        return Channels(path.z, f.phi, f.theta, psi_end), extra

    def flow(self, carry: PositionCarry, sampled: Sampled, params: Params):
        """The inner references as a function of (t, s, outer state), the outer state, and
        its rate."""

        def refs(t, st, z):
            return inner_references(
                self.kind, self.yaw, t, st, z, params, self.outer, self.rotor_limit
            )[:3]

        f = carry.filter
        rx, ry = sampled.pending[2]
        return refs, f, OuterState(f.dphi, sampled.ddr.phi, f.dtheta, sampled.ddr.theta, rx, ry)

    def path(self, t, params: Params):
        return trajectory.POSITION_REFERENCES[self.kind](t, params.ref)
