"""The closed loop in one ``lax.scan``: ZOH controller, mixer, RK4 plant, online indices.

One vehicle per call (:func:`rollout`); :func:`simulate` validates and jits it,
:func:`simulate_batch` vmaps it over any leaves given as ``(N,)`` arrays.

Timeline of one control sample k (t_k = k dt_ctrl, SPEC 7):

1. the controller samples the state, evaluates the reference and its derivatives, and
   computes u with the residual rotor speed Wr of the previous interval;
2. the mixer turns u into rotor-speed commands (model l, b, d; clipped to [0, w_max]);
3. for each of the ``dt_ctrl/dt`` plant steps: the rotors move towards their commands
   (first-order lag, none by default), the realised thrust and torques are applied over one
   RK4 step, the indices add that step's terms, and the failure checks of SPEC 8 run;
4. the super-twisting integral term w advances by explicit Euler over dt_ctrl.

A variant that fails is marked with the time and reason; its whole carry is frozen from
then on (``jnp.where``), so it never turns a neighbour's numbers into NaN. The check runs on
the state sampled at each plant step t_k (and at T): ``t_diverged`` is the first t_k at
which the state is out of bounds, and the frozen ``final_state`` is that state. Under
``Settings.guard_nonfinite`` a plant step that would produce a non-finite state or index sum
is not taken: the variant fails (``Reason.NON_FINITE`` at t_k + dt, the offending components
in ``Result.nonfinite``) keeping its last finite state and sums. :func:`simulate` and
:func:`simulate_batch` re-run with it exactly the variants that went non-finite, so what they
return is never NaN or inf.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxquad._xla import compiler
from jaxquad._xla.fusion import once
from jaxquad.control.super_twisting import control
from jaxquad.errors import ConfigError
from jaxquad.physics.dynamics import rk4_step, vector_field
from jaxquad.physics.mixer import motor_lag, realised_input, rotor_commands, rpm
from jaxquad.physics.params import Params, uses_disturbance, uses_noise, validate, with_values
from jaxquad.physics.state import CHANNELS, Channels, Input, Rotors, State, channel_outputs
from jaxquad.references import outer_loop
from jaxquad.references import paths as trajectory
from jaxquad.references.angles import REFERENCES, with_derivatives
from jaxquad.references.outer_loop import FilterState
from jaxquad.references.paths import Path
from jaxquad.sim import indices as ix
from jaxquad.sim.failure import INDEX_OVERFLOW_BIT, Reason
from jaxquad.sim.failure import message as failure_message
from jaxquad.sim.settings import Settings
from jaxquad.stability import a_posteriori as stability


class Status(NamedTuple):
    """Failure flag, time [s] (NaN while alive), reason code (:class:`~jaxquad.sim.failure.Reason`)
    and, for a non-finite failure, the mask of what went non-finite (:mod:`jaxquad.sim.failure`)."""

    diverged: bool
    t_diverged: float
    reason: int
    nonfinite: int


class Carry(NamedTuple):
    """Everything the scan carries for one vehicle (all scalar leaves)."""

    s: State  # plant state
    w: Channels  # super-twisting integral terms
    rotors: Rotors  # actual rotor speeds [rad/s]
    Wr: float  # residual rotor speed of the last interval [rad/s]
    acc: Channels  # a ChannelAccumulator per channel
    peak_w: float  # peak rotor speed [rad/s]
    status: Status
    stab: Channels | None = None  # a-posteriori extrema of (3.4), if settings.stability
    outer: tuple | None = None  # position references: (FilterState, (x, y) accumulators,
    #   time with the tilt limit active [s])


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


class Result(NamedTuple):
    """What a rollout returns (leaves scalar for one vehicle, ``(N,)`` for a batch).

    Attributes:
        metrics: a :class:`~jaxquad.sim.indices.ChannelIndices` per channel (z, phi, theta, psi).
        peak_rpm: peak rotor speed [rpm]. diverged: failure flag. t_diverged: time [s] of
        failure (NaN if none). reason: failure code (:class:`~jaxquad.sim.failure.Reason`);
        nonfinite: what went non-finite, for that reason (:mod:`jaxquad.sim.failure`).
        final_error: r(T) - y(T) per channel [m, rad]. final_state: state at T (or frozen at
        failure; the last finite state for a non-finite failure). trajectory:
        :class:`Trajectory` or None.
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

    def to_dict(self) -> dict:
        """The ``--json`` layout: plain Python numbers (one vehicle only)."""
        metrics = {
            ch: {name: float(getattr(getattr(self.metrics, ch), name)) for name in ix.INDEX_NAMES}
            for ch in CHANNELS
        }
        t_div = float(self.t_diverged)
        return {
            "metrics": metrics,
            "peak_rpm": float(self.peak_rpm),
            "diverged": bool(self.diverged),
            "t_diverged": None if math.isnan(t_div) else t_div,
            "reason": failure_message(int(self.reason), int(self.nonfinite)),
            "final_error": {ch: float(getattr(self.final_error, ch)) for ch in CHANNELS},
            **self._position_dict(),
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
        }

    def columns(self) -> dict[str, np.ndarray]:
        """Flat table columns: ``z.ISE``, ``phi.IAE``, ..., ``peak_rpm``, ``diverged``, ..."""
        out = {}
        for ch in CHANNELS:
            m = getattr(self.metrics, ch)
            for name in ix.INDEX_NAMES:
                out[f"{ch}.{name}"] = np.asarray(getattr(m, name))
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
        return out


def _freeze(alive, new, old):
    """``new`` where alive, else ``old``, leaf by leaf."""
    return jax.tree.map(lambda a, b: jnp.where(alive, a, b), new, old)


def _failure(s: State, max_distance):
    """Reason code of SPEC 8 for state s (0: fine)."""
    finite = jnp.isfinite(jnp.asarray(0.0, s.x.dtype) + sum(s))  # NaN/inf anywhere
    angle = (jnp.abs(s.phi) >= jnp.pi / 2) | (jnp.abs(s.theta) >= jnp.pi / 2)
    far = s.x * s.x + s.y * s.y + s.z * s.z > max_distance * max_distance
    return jnp.where(
        ~finite,
        int(Reason.NON_FINITE),
        jnp.where(angle, int(Reason.ANGLE_BOUND), jnp.where(far, int(Reason.DISTANCE), 0)),
    )


def _fail(status: Status, fails, t, reason, mask=None) -> Status:
    """Mark a variant failed at time t with ``reason`` (and non-finite ``mask``) where ``fails``
    holds and it has not failed before: the first failure is the one reported."""
    fails = fails & ~status.diverged
    nonfinite = status.nonfinite if mask is None else jnp.where(fails, mask, status.nonfinite)
    return Status(
        status.diverged | fails,
        jnp.where(fails, t, status.t_diverged),
        jnp.where(fails, reason, status.reason).astype(jnp.int32),
        jnp.asarray(nonfinite).astype(jnp.int32),
    )


def _check(status: Status, s: State, t, max_distance) -> Status:
    """Mark a variant failed at time t if its state s violates SPEC 8 (first time only)."""
    reason = _failure(s, max_distance)
    return _fail(status, reason > 0, t, reason)


def _nonfinite_mask(s: State):
    """Bit i set where state component i is NaN or inf; only the index bit (12) when none is
    (then an index sum overflowed)."""
    mask = sum(jnp.where(jnp.isfinite(v), 0, 1 << i) for i, v in enumerate(s))
    return jnp.where(mask == 0, 1 << INDEX_OVERFLOW_BIT, mask).astype(jnp.int32)


def _step_check(s: State, acc: Channels):
    """One number that is inf or NaN when anything of a step is: the sum of the new state
    and of every growing index sum (inf or NaN anywhere makes the sum non-finite)."""
    sums = sum(a.ISE + a.IAE + a.ITSE + a.ITAE + a.effort + a.variation + a.peak_u for a in acc)
    return sum(s) + sums


def _guarded_step(alive, s_new: State, acc: Channels, r: Channels, y: Channels, u: Channels, t, dt):
    """The plant step's update under ``Settings.guard_nonfinite``: a step that would make the
    state or an index sum non-finite is not taken, so the variant keeps its last finite state
    and sums (frozen by select, never by a zero weight: 0 * inf is NaN).

    Returns:
        (new state, with its leaves materialised), (new accumulators), taken (bool).
    """
    # once: the test and the carry's selects all read the new state and the test; XLA would
    # otherwise recompute the RK4 combination and the ~40-term sum in each of ~60 outputs
    s_new = State(*(once(v) for v in s_new))
    acc_new = Channels(
        *(ix.update_channel(a, ri - yi, ui, t, dt, True) for a, ri, yi, ui in zip(acc, r, y, u))
    )
    taken = alive & jnp.isfinite(once(_step_check(s_new, acc_new)))
    return s_new, _freeze(taken, acc_new, acc), taken


def _check_position(status: Status, s: State, t, params: Params, cfg: Settings) -> Status:
    """Position references: failure (reason 4) when |p_ref(t) - p| exceeds the bound."""
    path = trajectory.POSITION_REFERENCES[cfg.reference](t, params.ref)
    ex, ey, ez = path.x - s.x, path.y - s.y, path.z - s.z
    far = ex * ex + ey * ey + ez * ez > cfg.max_position_error**2
    return _fail(status, far, t, int(Reason.POSITION_ERROR))


def _check_all(status: Status, s: State, t, params: Params, cfg: Settings) -> Status:
    """Every failure check of SPEC 8 (and the position bound) for the state s at time t."""
    status = _check(status, s, t, cfg.max_distance)
    if cfg.position:
        status = _check_position(status, s, t, params, cfg)
    return status


def _initial_state(params: Params, cfg: Settings, dtype) -> State:
    """``Params.init``, plus the path's start and velocity for position references."""
    s0 = jax.tree.map(lambda v: jnp.asarray(v, dtype), params.init)
    if not cfg.position or cfg.start == "rest":
        return s0
    p, dp, _ = trajectory.with_derivatives(cfg.reference, jnp.zeros((), dtype), params.ref)
    return s0._replace(
        x=s0.x + p.x, y=s0.y + p.y, z=s0.z + p.z, dx=s0.dx + dp.x, dy=s0.dy + dp.y, dz=s0.dz + dp.z
    )


def _init_carry(params: Params, dtype, cfg: Settings) -> Carry:
    zero = jnp.zeros((), dtype)
    m = params.model
    # Motors start at the model's hover speed (Wr = 0); only matters with a motor lag.
    hover = jnp.sqrt(m.m * m.g / (4.0 * m.b)).astype(dtype)
    acc = ix.init_channel(dtype)
    outer = None
    if cfg.position:
        outer = (FilterState(zero, zero, zero, zero), (acc, acc), zero)
    return Carry(
        s=_initial_state(params, cfg, dtype),
        outer=outer,
        w=Channels(zero, zero, zero, zero),
        rotors=Rotors(hover, hover, hover, hover),
        Wr=zero,
        acc=Channels(acc, acc, acc, acc),
        peak_w=zero,
        status=Status(
            jnp.asarray(False),
            jnp.asarray(jnp.nan, dtype),
            jnp.asarray(0, jnp.int32),
            jnp.asarray(0, jnp.int32),
        ),
        stab=Channels(*([stability.init_accumulator(dtype)] * 4)) if cfg.stability else None,
    )


def measured_state(s: State, k, params: Params, cfg: Settings, key) -> State:
    """The state the controller sees at sample k: s plus Gaussian noise if enabled.

    The noise of sample k comes from ``fold_in(key, k)``, so it depends only on the variant's
    key and the sample, never on the batch or chunk the variant runs in.
    """
    if not cfg.noise:
        return s
    z = jax.random.normal(jax.random.fold_in(key, k), (len(s),), s.x.dtype)
    return State(*(si + std * z[i] for i, (si, std) in enumerate(zip(s, params.noise))))


def outer_references(t, s: State, f: FilterState, params: Params, cfg: Settings):
    """Inner-loop references from a position reference (module :mod:`jaxquad.references.outer_loop`).

    A pure function of time, the (measured) state and the command-filter state, so the
    stability module can differentiate it along the flow.

    Returns:
        (r, dr, ddr) for the channels z, phi, theta, psi; the filter's acceleration
        (ddphi, ddtheta); and whether the tilt limit clipped the set-points.
    """
    o = params.outer
    p, dp, ddp = trajectory.with_derivatives(cfg.reference, t, params.ref)
    if cfg.yaw == "path":

        def heading(tt):
            _, v, _ = trajectory.with_derivatives(cfg.reference, tt, params.ref)
            return jnp.arctan2(v.y, v.x)

        (psi_d, dpsi_d), (_, ddpsi_d) = jax.jvp(
            lambda tt: jax.jvp(heading, (tt,), (jnp.ones_like(tt),)), (t,), (jnp.ones_like(t),)
        )
        # atan2 wraps at +/- pi: take the branch of the heading nearest the measured yaw, so
        # the yaw loop never sees a 2 pi jump
        psi_d = psi_d + 2.0 * jnp.pi * jnp.round(
            jax.lax.stop_gradient(s.psi - psi_d) / (2.0 * jnp.pi)
        )
    else:
        psi_d = dpsi_d = ddpsi_d = jnp.zeros_like(t)
    ax, ay, az = outer_loop.commanded_acceleration(p, dp, ddp, s, o, params.model)
    phi_raw, theta_raw, _ = outer_loop.inversion(ax, ay, az, psi_d, params.model.g)
    limited = (jnp.abs(phi_raw) > o.tilt_max) | (jnp.abs(theta_raw) > o.tilt_max)
    phi_d = jnp.clip(phi_raw, -o.tilt_max, o.tilt_max)
    theta_d = jnp.clip(theta_raw, -o.tilt_max, o.tilt_max)
    ddphi, ddtheta = outer_loop.filter_acceleration(f, phi_d, theta_d, o.wn, o.zeta)
    r = Channels(p.z, f.phi, f.theta, psi_d)
    dr = Channels(dp.z, f.dphi, f.dtheta, dpsi_d)
    ddr = Channels(ddp.z, ddphi, ddtheta, ddpsi_d)
    return r, dr, ddr, limited


def _control_sample(carry: Carry, k, params: Params, cfg: Settings, record: bool, key=None):
    """Advance one control interval (steps 1-4 of the module docstring)."""
    dtype = carry.s.x.dtype
    dt_c = jnp.asarray(cfg.dt_ctrl, dtype)
    dt = jnp.asarray(cfg.dt, dtype)
    t0 = k.astype(dtype) * dt_c
    seen = measured_state(carry.s, k, params, cfg, key)
    if cfg.position:
        r, dr, ddr, limited = outer_references(t0, seen, carry.outer[0], params, cfg)
        f = carry.outer[0]
        outer_next = (outer_loop.euler_step(f, ddr.phi, ddr.theta, dt_c), limited)
    else:
        r, dr, ddr = with_derivatives(cfg.reference, t0, params.ref)
    u_cmd, w_next, sigma = control(
        cfg.law,
        seen,
        carry.Wr,
        r,
        dr,
        ddr,
        carry.w,
        params.gains,
        params.model,
        dt_c,
        cfg.aero_moment,
        cfg.smooth,
        params.eps,
    )
    u_cmd = Channels(*(once(v) for v in u_cmd))
    w_cmd = Rotors(*(once(v) for v in rotor_commands(u_cmd, params.model, params.plant.w_max)))
    ref_fn = None if cfg.position else REFERENCES[cfg.reference]
    disturbance = params.disturbance if cfg.disturbance else None

    def plant_step(j, c: Carry) -> Carry:
        t = t0 + j * dt
        # The carry's status already holds the check of the state entering this step (made
        # at the end of the previous one), so ``alive`` is a buffer every output reads; a
        # check computed here would be recomputed inside each of the ~60 outputs' fusions.
        alive = ~c.status.diverged
        if cfg.position:
            path = trajectory.POSITION_REFERENCES[cfg.reference](t, params.ref)
            ex, ey = path.x - c.s.x, path.y - c.s.y
        rotors = motor_lag(c.rotors, w_cmd, params.plant.tau_motor, dt)
        # once: every RK4 stage reads these; recomputing the rotor chain (safe square
        # root, clip, lag, squares) inside each of the stages' fusions cost 1.5x
        inp = Input(*(once(v) for v in realised_input(rotors, params.plant)))
        if cfg.substeps == 1:
            rj = r
        elif cfg.position:  # z follows the path between samples; angles are held
            rj = r._replace(z=path.z)
        else:
            rj = ref_fn(t, params.ref)
        y, _ = channel_outputs(c.s)
        u = Channels(inp.u1, inp.u2, inp.u3, inp.u4)
        s_new = rk4_step(vector_field, t, c.s, inp, params.plant, dt, cfg.aero_moment, disturbance)
        if cfg.guard_nonfinite:
            s_new, acc, taken = _guarded_step(alive, s_new, c.acc, rj, y, u, t, dt)
        else:
            taken = alive
            acc = Channels(
                *(
                    ix.update_channel(a, ri - yi, ui, t, dt, alive)
                    for a, ri, yi, ui in zip(c.acc, rj, y, u)
                )
            )
        peak = jnp.maximum(jnp.maximum(rotors.w1, rotors.w2), jnp.maximum(rotors.w3, rotors.w4))
        outer = c.outer
        if cfg.position:
            zero = jnp.zeros_like(ex)
            pacc = tuple(
                ix.update_channel(a, e, zero, t, dt, taken) for a, e in zip(c.outer[1], (ex, ey))
            )
            outer = (c.outer[0], pacc, c.outer[2])
        s_next = _freeze(taken, s_new, c.s)
        status = _check_all(c.status, s_next, t + dt, params, cfg)
        if cfg.guard_nonfinite:
            status = _fail(
                status, alive & ~taken, t + dt, int(Reason.NON_FINITE), _nonfinite_mask(s_new)
            )
        return Carry(
            s=s_next,
            w=c.w,
            rotors=_freeze(taken, rotors, c.rotors),
            Wr=jnp.where(taken, inp.Wr, c.Wr),
            acc=acc,
            peak_w=jnp.where(taken, jnp.maximum(c.peak_w, peak), c.peak_w),
            status=status,
            stab=c.stab,
            outer=outer,
        )

    alive0 = ~carry.status.diverged
    if cfg.substeps == 1:
        out = plant_step(0, carry)
    else:
        out = jax.lax.fori_loop(0, cfg.substeps, plant_step, carry)
    # guarded: an interval that went non-finite advances nothing (w_next and the input may be)
    advance = (
        alive0 & (out.status.reason != int(Reason.NON_FINITE)) if cfg.guard_nonfinite else alive0
    )
    out = out._replace(w=_freeze(advance, w_next, carry.w))
    if cfg.position:
        filt, limited = outer_next
        # the filter stops with the variant, also when a plant sub-step inside the interval fails
        keep = alive0 & ~out.status.diverged
        out = out._replace(
            outer=(
                _freeze(keep, filt, carry.outer[0]),
                out.outer[1],
                out.outer[2] + jnp.where(keep & limited, dt_c, 0.0),
            )
        )
    if cfg.stability or record:  # the input of the interval's first plant step
        rotors0 = motor_lag(carry.rotors, w_cmd, params.plant.tau_motor, dt)
        inp0 = realised_input(rotors0, params.plant)
    if cfg.stability:
        if cfg.position:

            def refs(t, st, z):
                return outer_references(t, st, z, params, cfg)[:3]

            z, dz = carry.outer[0], FilterState(f.dphi, ddr.phi, f.dtheta, ddr.theta)
        else:

            def refs(t, st, z):
                return with_derivatives(cfg.reference, t, params.ref)

            z, dz = (), ()
        out = out._replace(
            stab=stability.update(
                carry.stab,
                cfg.law,
                t0,
                carry.s,
                inp0,
                carry.Wr,
                params,
                refs,
                z,
                dz,
                cfg.aero_moment,
                advance,
                disturbance,
            )
        )
    if not record:
        return out, None
    path = trajectory.POSITION_REFERENCES[cfg.reference](t0, params.ref) if cfg.position else None
    rec = Trajectory(
        t=t0,
        s=carry.s,
        r=r,
        u=Channels(inp0.u1, inp0.u2, inp0.u3, inp0.u4),
        sigma=sigma,
        w=rotors0,
        path=path,
    )
    return out, rec


def rollout(params: Params, settings: Settings, key=None) -> Result:
    """Simulate one vehicle over [0, T] (pure function: jit, vmap, grad it freely).

    Args:
        params: parameter tree (scalar leaves). Leaves must already have the dtype wanted.
        settings: static settings.
        key: PRNG key (``jax.random.PRNGKey``) of this variant's measurement noise; needed
            only when ``settings.noise`` is on.

    Returns:
        :class:`Result` with scalar leaves (and a trajectory if ``record_every > 0``).
    """
    cfg = settings
    dtype = jnp.float64 if cfg.x64 else jnp.float32
    carry = _init_carry(params, dtype, cfg)
    # the initial state is checked here, every later one at the end of the step making it
    carry = carry._replace(
        status=_check_all(carry.status, carry.s, jnp.zeros((), dtype), params, cfg)
    )
    ks = jnp.arange(cfg.n_ctrl, dtype=jnp.int32)
    record = cfg.record_every > 0
    if cfg.noise and key is None:
        raise ValueError("settings.noise needs a PRNG key")
    step = functools.partial(_control_sample, params=params, cfg=cfg, record=record, key=key)
    if not record and cfg.checkpoint_every:
        # Reverse mode stores one carry per block and recomputes inside a block:
        # memory ~ (n/b + b) carries instead of n (b = checkpoint_every; sqrt(n) is best).
        # Inside a block each step is rematerialised too, so the backward pass stores one
        # carry per step instead of the step's hundreds of intermediates, whose writing
        # dominated the gradient (benchmarks/README.md, item 5).
        remat_step = jax.checkpoint(step, prevent_cse=False)

        @jax.checkpoint
        def block(c, kb):
            if cfg.truncate_gradient:
                # Truncated backpropagation: a chattering loop's sensitivities grow without
                # bound over many samples (measured 1e107 after 1 s under the paper law), so
                # the gradient follows the gains through each block only, not across blocks.
                c = c._replace(
                    s=jax.lax.stop_gradient(c.s),
                    w=jax.lax.stop_gradient(c.w),
                    rotors=jax.lax.stop_gradient(c.rotors),
                    Wr=jax.lax.stop_gradient(c.Wr),
                )
            return jax.lax.scan(remat_step, c, kb, unroll=cfg.unroll)[0], None

        carry, _ = jax.lax.scan(block, carry, ks.reshape(-1, cfg.checkpoint_every))
        traj = None
    elif not record:
        carry, _ = jax.lax.scan(step, carry, ks, unroll=cfg.unroll)
        traj = None
    else:
        blocks = ks.reshape(-1, cfg.record_every)

        def block(c, kb):
            c, recs = jax.lax.scan(step, c, kb, unroll=cfg.unroll)
            return c, jax.tree.map(lambda a: a[0], recs)

        carry, traj = jax.lax.scan(block, carry, blocks)
    return _finish(carry, params, cfg, traj)


def _finish(carry: Carry, params: Params, cfg: Settings, traj) -> Result:
    T = cfg.T
    metrics = Channels(*(ix.finalize_channel(a, T) for a in carry.acc))
    t_end = jnp.where(
        carry.status.diverged, carry.status.t_diverged, jnp.asarray(T, carry.s.x.dtype)
    )
    y_end, _ = channel_outputs(carry.s)
    extra = {}
    if cfg.position:
        f = carry.outer[0]
        path = trajectory.POSITION_REFERENCES[cfg.reference](t_end, params.ref)
        psi_end = outer_references(t_end, carry.s, f, params, cfg)[0].psi
        r_end = Channels(path.z, f.phi, f.theta, psi_end)
        extra = dict(
            position_metrics=tuple(ix.finalize_channel(a, T) for a in carry.outer[1]),
            tilt_limited=carry.outer[2] > 0,
            tilt_limited_time=carry.outer[2],
        )
    else:
        r_end = REFERENCES[cfg.reference](t_end, params.ref)
    final_error = Channels(*(ri - yi for ri, yi in zip(r_end, y_end)))
    return Result(
        metrics=metrics,
        peak_rpm=rpm(carry.peak_w),
        diverged=carry.status.diverged,
        t_diverged=carry.status.t_diverged,
        reason=carry.status.reason,
        nonfinite=carry.status.nonfinite,
        final_error=final_error,
        final_state=carry.s,
        trajectory=traj,
        stability=carry.stab,
        **extra,
    )


# ----------------------------------------------------------------------------- entry points
def ensure_precision(settings: Settings) -> None:
    """Turn on float64 support process-wide when a float64 run is asked for."""
    if settings.x64 and not jax.config.jax_enable_x64:
        jax.config.update("jax_enable_x64", True)


def cast(tree, settings: Settings):
    """Cast every leaf to the run's float dtype."""
    dtype = jnp.float64 if settings.x64 else jnp.float32
    return jax.tree.map(lambda v: jnp.asarray(v, dtype), tree)


def with_features(params: Params, settings: Settings) -> Settings:
    """Turn on the static disturbance/noise paths when the (concrete) parameters use them."""
    import dataclasses

    if uses_disturbance(params) and not settings.disturbance:
        settings = dataclasses.replace(settings, disturbance=True)
    if uses_noise(params) and not settings.noise:
        settings = dataclasses.replace(settings, noise=True)
    return settings


def check_seed(seed) -> None:
    """Refuse a seed JAX would truncate: keys keep 32 bits (2**32 repeats seed 0's noise)."""
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or not 0 <= seed < 2**32:
        raise ConfigError(
            "seed", f"value {seed!r} is out of range; allowed: integer 0..{2**32 - 1}"
        )


def variant_keys(seed: int, index) -> jax.Array:
    """Per-variant PRNG keys: ``fold_in(PRNGKey(seed), variant index)``; index shape (N,)."""
    return fold_in_each(jax.random.PRNGKey(seed), index)


def fold_in_each(base_key, index) -> jax.Array:
    """``fold_in(base_key, i)`` for every i of ``index`` (N,): the keys of :func:`variant_keys`
    from an already made base key (traceable; used inside the compiled batch)."""
    return jax.vmap(lambda i: jax.random.fold_in(base_key, i))(jnp.asarray(index, jnp.uint32))


_rollout_jit = compiler.jit(rollout, static_argnums=1)


def simulate(
    params: Params | None = None, settings: Settings | None = None, seed: int = 0
) -> Result:
    """Validate, compile (once per settings) and run one vehicle.

    Args:
        params: parameter tree; defaults to the paper's vehicle and Table I gains.
        settings: static settings; defaults to :class:`Settings()`.
        seed: measurement-noise seed (the run is variant 0 of that seed).

    Returns:
        :class:`Result` with scalar leaves.

    Raises:
        ConfigError: a leaf is out of range (before anything is compiled).
    """
    params = Params() if params is None else params
    settings = Settings() if settings is None else settings
    check_seed(seed)
    validate(params)
    settings = with_features(params, settings)
    ensure_precision(settings)
    params, key = cast(params, settings), variant_keys(seed, [0])[0]
    result = _rollout_jit(params, settings, key)
    if _went_nonfinite(result).any():
        result = _rollout_jit(params, _guarded(settings), key)
    return result


def _put_rows(rows: np.ndarray, a, b):
    """``a`` with its rows ``rows`` replaced by the first ``len(rows)`` rows of ``b``."""
    return a.at[rows].set(b[: len(rows)])


def _guarded(settings: Settings) -> Settings:
    import dataclasses

    return dataclasses.replace(settings, guard_nonfinite=True)


def _went_nonfinite(result: Result) -> np.ndarray:
    """Variants to re-run with the guarded step: failed as non-finite, or holding a
    non-finite index or final value (an index sum that overflowed); bool, shape of a leaf."""
    bad = np.asarray(result.reason) == int(Reason.NON_FINITE)
    for leaf in jax.tree.leaves(
        (result.metrics, result.peak_rpm, result.final_error, result.position_metrics)
    ):
        bad = bad | ~np.isfinite(np.asarray(leaf))
    return bad


def _rerun_guarded(
    result: Result, base: Params, overrides: dict, settings: Settings, seed_key, index: np.ndarray
) -> Result:
    """``result`` with the variants that went non-finite re-run under ``guard_nonfinite``
    (in batches of ``ALIGN_PER_DEVICE`` rows: one more compiled shape, and only when needed)."""
    rows = np.flatnonzero(_went_nonfinite(result))
    if not len(rows):
        return result
    guarded = _guarded(settings)
    for start in range(0, len(rows), ALIGN_PER_DEVICE):
        take = rows[padded_rows(len(rows), ALIGN_PER_DEVICE, start)]
        ov = {key: v[take] for key, v in overrides.items()}
        fixed = _batched(base, ov, guarded, seed_key, index[take])
        done = take[: min(ALIGN_PER_DEVICE, len(rows) - start)]
        result = jax.tree.map(functools.partial(_put_rows, done), result, fixed)
    return result


@functools.partial(compiler.jit, static_argnums=2)
def _batched(base: Params, overrides: dict, settings: Settings, seed_key, index) -> Result:
    # the variants' noise keys are made here, inside the compiled call: made eagerly they
    # cost ~0.3 s of dispatch before the first call (and are dead code without noise)
    keys = fold_in_each(seed_key, index)
    return jax.vmap(lambda ov, key: rollout(with_values(base, ov), settings, key))(overrides, keys)


@functools.partial(jax.jit, static_argnums=1)
def _head(tree, rows: int):
    """The first ``rows`` rows of every leaf: one compiled call (~60 eager slices of the
    result cost ~0.2 s of dispatch on a first call)."""
    return jax.tree.map(lambda a: a[:rows], tree)


@jax.jit
def _join(parts):
    """Leaf-wise concatenation of the chunks' results (one compiled call)."""
    return jax.tree.map(lambda *a: jnp.concatenate(a), *parts)


def chunk_size(n: int, ndev: int, chunk: int) -> int:
    """Rows per call of the compiled rollout when N = ``n`` variants run over ``ndev`` devices
    in chunks of at most ``chunk``: near-equal chunks, each rounded up to a multiple of
    ``ALIGN_PER_DEVICE`` rows per device (XLA's vector loops run 1.9x slower on odd
    per-device lengths; measured: N = 10,002 against 10,000)."""
    pieces = -(-n // chunk)
    unit = ndev * ALIGN_PER_DEVICE
    return -(-n // (pieces * unit)) * unit


def padded_rows(n: int, size: int, start: int = 0) -> np.ndarray:
    """Row positions start .. start + size - 1 of an n-row batch, those past the end repeating
    row n - 1: how every fixed-shape call here pads its last, shorter batch."""
    return np.minimum(np.arange(start, start + size), n - 1)


#: Variants per CPU device in one call of the compiled rollout: past a few thousand the ~100
#: arrays of a step no longer fit the cache (measured: 3.5e7 variant-steps/s at 5,000 per
#: device, 2.1e7 at 50,000), so :func:`simulate_batch` runs larger batches in chunks.
CHUNK_PER_DEVICE = 8192
#: The same on an accelerator, which needs a wide batch to fill it and has no such cache
#: edge; a few KB of carry and temporaries per variant, so a chunk takes a few GB.
CHUNK_PER_ACCELERATOR = 1 << 20
#: Rows per device a chunk is rounded up to (see :func:`simulate_batch`).
ALIGN_PER_DEVICE = 16


def simulate_batch(
    overrides: dict,
    params: Params | None = None,
    settings: Settings | None = None,
    seed: int = 0,
    first_index: int = 0,
    variant_index=None,
    sharding=None,
    chunk: int | None = None,
) -> Result:
    """Run N variants at once: ``overrides`` maps dotted keys to ``(N,)`` arrays.

    Example: ``simulate_batch({"plant.m": np.linspace(0.4, 0.6, 8)})``. Leaves not named
    keep their value from ``params``. Variant i gets the noise key of global index
    ``first_index + i``, or ``variant_index[i]`` when given (so chunked and unchunked runs
    agree).

    Args:
        sharding: optional ``jax.sharding.Sharding`` for the batch axis (see
            :mod:`jaxquad.studies.sweep`); the computation follows the data.
        chunk: variants per call of the compiled rollout (default ``CHUNK_PER_DEVICE``, on
            an accelerator ``CHUNK_PER_ACCELERATOR``, times the number of devices the
            sharding spans); larger batches run in near-equal
            chunks with one compiled shape, padded to ``ALIGN_PER_DEVICE`` rows per device.

    Returns:
        A :class:`Result` whose leaves have shape (N,).
    """
    params = Params() if params is None else params
    settings = Settings() if settings is None else settings
    check_seed(seed)
    if not overrides:
        raise ValueError("simulate_batch needs at least one varied key")
    sizes = {k: np.shape(v) for k, v in overrides.items()}
    n = {s[0] if len(s) == 1 else None for s in sizes.values()}
    if len(n) != 1 or None in n:
        raise ValueError(f"overrides must be 1-D arrays of one common length; got shapes {sizes}")
    full = with_values(params, {k: np.asarray(v, float) for k, v in overrides.items()})
    validate(full)
    settings = with_features(full, settings)
    ensure_precision(settings)
    # on the host: padding and chunking are numpy indexing (device gathers of each leaf
    # cost ~0.3 s of dispatch and compilation on a first call)
    host_dtype = np.float64 if settings.x64 else np.float32
    overrides = {k: np.asarray(v, host_dtype) for k, v in overrides.items()}
    n = n.pop()
    index = first_index + np.arange(n) if variant_index is None else variant_index
    if n == 0 or len(index) != n:
        raise ValueError(
            f"simulate_batch needs N >= 1 variants and one variant_index per variant; "
            f"got N = {n}, {len(index)} indices"
        )
    index = np.asarray(index).astype(np.uint32)
    seed_key = jax.random.PRNGKey(seed)
    base = cast(params, settings)
    ndev = len(sharding.device_set) if sharding is not None else 1
    if chunk is None:
        platform = (
            next(iter(sharding.device_set)).platform
            if sharding is not None
            else jax.default_backend()
        )
        chunk = (CHUNK_PER_DEVICE if platform == "cpu" else CHUNK_PER_ACCELERATOR) * ndev
    # the last variant is repeated as padding of the last chunk, dropped from the result
    size = chunk_size(n, ndev, chunk)
    parts = []
    for start in range(0, n, size):
        stop = min(start + size, n)
        rows = padded_rows(n, size, start)
        ov, ix = {k: v[rows] for k, v in overrides.items()}, index[rows]
        ov, ix = jax.device_put((ov, ix), sharding) if sharding is not None else (ov, ix)
        res = _batched(base, ov, settings, seed_key, ix)
        parts.append(res if stop - start == size else _head(res, stop - start))
    result = parts[0] if len(parts) == 1 else _join(parts)
    return _rerun_guarded(result, base, overrides, settings, seed_key, index)
