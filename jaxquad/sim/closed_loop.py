"""The closed loop in one ``lax.scan``: ZOH controller, mixer, RK4 plant, online indices.

One vehicle per call (:func:`rollout`); :mod:`jaxquad.sim.batch` validates, jits and vmaps it
(``simulate``, ``simulate_batch``), :mod:`jaxquad.sim.result` holds what it returns.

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
in ``Result.nonfinite``) keeping its last finite state and sums.
:func:`~jaxquad.sim.batch.simulate` and :func:`~jaxquad.sim.batch.simulate_batch` re-run with
it exactly the variants that went non-finite, so what they return is never NaN or inf.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxquad._xla.fusion import once
from jaxquad.control.super_twisting import control
from jaxquad.physics.dynamics import rk4_step, vector_field
from jaxquad.physics.mixer import motor_lag, realised_input, rotor_commands, rpm
from jaxquad.physics.params import Params
from jaxquad.physics.state import Channels, Input, Rotors, State, channel_outputs
from jaxquad.references import outer_loop
from jaxquad.references import paths as trajectory
from jaxquad.references.angles import REFERENCES, with_derivatives
from jaxquad.references.outer_loop import FilterState
from jaxquad.sim import indices as ix
from jaxquad.sim.failure import INDEX_OVERFLOW_BIT, Reason
from jaxquad.sim.result import Result, Trajectory
from jaxquad.sim.settings import Settings
from jaxquad.stability import a_posteriori as stability


class Status(NamedTuple):
    """Failure flag, time [s] (NaN while alive), reason code (:class:`~jaxquad.sim.failure.Reason`)
    and, under ``Settings.guard_nonfinite``, the mask of what went non-finite
    (:mod:`jaxquad.sim.failure`; None otherwise: the unguarded carry does not hold it, so its
    compiled loop, and the tuner's gradient through it, are those of a carry without it)."""

    diverged: bool
    t_diverged: float
    reason: int
    nonfinite: int | None = None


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
    nonfinite = status.nonfinite
    if mask is not None:
        nonfinite = jnp.where(fails, mask, nonfinite).astype(jnp.int32)
    return Status(
        status.diverged | fails,
        jnp.where(fails, t, status.t_diverged),
        jnp.where(fails, reason, status.reason).astype(jnp.int32),
        nonfinite,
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
            jnp.asarray(0, jnp.int32) if cfg.guard_nonfinite else None,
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
        if not cfg.guard_nonfinite:
            # traced before the RK4 step: the trace order steers XLA's fusion and so the
            # rounding of the backward pass, and the committed tuning reports depend on it
            acc = Channels(
                *(
                    ix.update_channel(a, ri - yi, ui, t, dt, alive)
                    for a, ri, yi, ui in zip(c.acc, rj, y, u)
                )
            )
            taken = alive
        s_new = rk4_step(vector_field, t, c.s, inp, params.plant, dt, cfg.aero_moment, disturbance)
        if cfg.guard_nonfinite:
            s_new, acc, taken = _guarded_step(alive, s_new, c.acc, rj, y, u, t, dt)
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
        nonfinite=carry.status.reason * 0
        if carry.status.nonfinite is None
        else carry.status.nonfinite,
        final_error=final_error,
        final_state=carry.s,
        trajectory=traj,
        stability=carry.stab,
        **extra,
    )
