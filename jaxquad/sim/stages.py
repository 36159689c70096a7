"""The stages of one control sample, each a pure function for one vehicle.

In the order :func:`jaxquad.sim.closed_loop.control_sample` composes them (SPEC 7):

1. :func:`sense`: the state the controller sees (the sensor);
2. references (the strategy's ``sample``) and the control law (the controller's ``step``);
3. :func:`mix`: commanded inputs -> rotor-speed commands;
4. per plant step (:func:`plant_step`): :func:`actuate` (motor lag, realised thrust and
   torques), :func:`accumulate` (the indices add the step's terms), :func:`integrate` (one RK4
   step with the environment's wrench and, under ``Settings.aero``, the aerodynamic one),
   :func:`check_failure` (SPEC 8 and the reference's own bound); under
   ``Settings.guard_nonfinite`` :func:`guarded_update` replaces accumulate.

A variant that fails is frozen from then on (``jnp.where``), so it never turns a neighbour's
numbers into NaN.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax.numpy as jnp

from jaxquad._xla.fusion import once
from jaxquad.environment.base import Wrench, air_velocity
from jaxquad.metrics import indices as ix
from jaxquad.physics import actuation, aerodynamics
from jaxquad.physics.actuation import plant_at
from jaxquad.physics.dynamics import rk4_step, vector_field
from jaxquad.physics.mixer import motor_lag, realised_input, rotor_commands
from jaxquad.physics.params import Params
from jaxquad.physics.state import Channels, Input, Rotors, State, channel_outputs
from jaxquad.sim.failure import Reason, Status, fail, nonfinite_mask, state_violation
from jaxquad.sim.loop import Carry, Loop, freeze


class Interval(NamedTuple):
    """What every plant step of one control interval shares.

    Attributes:
        t0: time of the control sample [s]. dt: plant step [s]. r: the channels' references
        at t0. w_cmd: rotor-speed commands [rad/s] held over the interval.
    """

    t0: Any
    dt: Any
    r: Channels
    w_cmd: Rotors


def sense(loop: Loop, carry: Carry, k, params: Params, key):
    """The measured state at control sample k and the sensor's next state."""
    return loop.sensor.measure(carry.sensor, carry.s, k, params, key)


def mix(u_cmd: Channels, params: Params) -> Rotors:
    """Rotor-speed commands [rad/s] for commanded inputs (model l, b, d; clipped to
    [0, w_max]). once: every plant step's motor lag reads them."""
    return Rotors(*(once(v) for v in rotor_commands(u_cmd, params.model, params.plant.w_max)))


def plant_params(loop: Loop, t, params: Params) -> Params:
    """The parameters the plant sees at time t: with ``Settings.payload``, the true mass
    and inertias after the payload step (the model keeps the nominal ones)."""
    if not loop.settings.payload:
        return params
    return dataclasses.replace(params, plant=plant_at(t, params.plant, params.payload))


def actuate(loop: Loop, rotors: Rotors, w_cmd: Rotors, t, params: Params, dt, once=once):
    """The rotors after one plant step of first-order lag towards their commands, and the
    thrust, torques and residual speed they apply (:class:`Input`) at time t [s]. With
    ``Settings.actuation``: separate rise and fall time constants, and the rotors'
    efficiencies and fault (:mod:`jaxquad.physics.actuation`). ``once``: how the input's
    leaves are materialised (the identity where only one consumer reads them)."""
    p = params.plant
    if loop.settings.actuation:
        rotors = actuation.motor_lag(rotors, w_cmd, p.tau_motor, p.tau_fall, dt)
        efficiency = actuation.efficiencies(t, p, params.fault)
    else:
        rotors, efficiency = motor_lag(rotors, w_cmd, p.tau_motor, dt), None
    # once: every RK4 stage reads these; XLA would otherwise recompute the rotor chain (safe
    # square root, clip, lag, squares) inside each of the stages' fusions
    # (benchmarks/README.md, item 1)
    inp = Input(*(once(v) for v in realised_input(rotors, p, efficiency)))
    return rotors, inp


def accumulate(acc: Channels, r: Channels, y: Channels, u: Channels, t, dt, alive) -> Channels:
    """The four channels' indices with this plant step's terms (e = r - y, input u)."""
    return Channels(
        *(ix.update_channel(a, ri - yi, ui, t, dt, alive) for a, ri, yi, ui in zip(acc, r, y, u))
    )


def wrench_function(loop: Loop, env_state, params: Params, rotors: Rotors | None = None):
    """The external wrench as a function ``(t, s)`` for the plant, or None (neither part on).

    The environment's wrench, plus under ``Settings.aero`` the aerodynamic wrench of the
    airspeed (:mod:`jaxquad.physics.aerodynamics`): the vehicle's velocity relative to the
    environment's air (:func:`~jaxquad.environment.base.air_velocity`; still air without
    wind) and the rotor speeds ``rotors`` [rad/s] held over the step (needed then)."""
    env = loop.environment
    env_wrench = None if env is None else (lambda t, s: env.wrench(t, s, env_state, params))
    if not loop.settings.aero:
        return env_wrench
    if rotors is None:
        raise ValueError("wrench_function: Settings.aero needs the rotor speeds")
    air = air_velocity(env, env_state)
    # once: every RK4 stage reads the rotors' moments, which do not change over the step
    # (XLA would otherwise recompute the rotor chain in each stage's fusion); l2, of the
    # parameters alone, keeps their (weak) type
    plant = params.plant
    hm = aerodynamics.hub_moments(rotors, plant.frame, plant.l)
    hm = hm._replace(**{k: once(v) for k, v in hm._asdict().items() if k != "l2"})

    def total(t, s):
        force, moment = aerodynamics.wrench(s, hm, air, params.aero)
        w = Wrench(*force, *moment)
        return w if env_wrench is None else Wrench(*map(jnp.add, env_wrench(t, s), w))

    return total


def integrate(
    loop: Loop, t, s: State, inp: Input, params: Params, env_state, dt, rotors: Rotors
) -> State:
    """The plant state after one RK4 step of dt [s] with the input (realised by the rotor
    speeds ``rotors``) held."""
    external = wrench_function(loop, env_state, params, rotors)
    return rk4_step(vector_field, t, s, inp, params.plant, dt, loop.settings.aero_moment, external)


def _step_check(s: State, acc: Channels):
    """One number that is inf or NaN when anything of a step is: the sum of the new state
    and of every growing index sum (inf or NaN anywhere makes the sum non-finite)."""
    sums = sum(a.ISE + a.IAE + a.ITSE + a.ITAE + a.effort + a.variation + a.peak_u for a in acc)
    return sum(s) + sums


def guarded_update(alive, s_new: State, acc: Channels, r, y, u, t, dt):
    """The plant step's update under ``Settings.guard_nonfinite``: a step that would make the
    state or an index sum non-finite is not taken, so the variant keeps its last finite state
    and sums (frozen by select, never by a zero weight: 0 * inf is NaN).

    Returns:
        (new state, with its leaves materialised), (new accumulators), taken (bool).
    """
    # once: the test and the carry's selects all read the new state and the test; XLA would
    # otherwise recompute the RK4 combination and the ~40-term sum in each of ~60 outputs
    s_new = State(*(once(v) for v in s_new))
    acc_new = accumulate(acc, r, y, u, t, dt, True)
    taken = alive & jnp.isfinite(once(_step_check(s_new, acc_new)))
    return s_new, freeze(taken, acc_new, acc), taken


def check_failure(loop: Loop, status: Status, s: State, t, params: Params) -> Status:
    """Every failure check for the state s at time t: SPEC 8, then the reference's own bound
    (position references: ``Reason.POSITION_ERROR``). The first failure is the one kept."""
    if loop.settings.failure_checks:
        reason = state_violation(s, loop.settings.max_distance)
        status = fail(status, reason > 0, t, reason)
    far = loop.references.violation(s, t, params)
    if far is not None:
        status = fail(status, far, t, int(Reason.POSITION_ERROR))
    return status


def plant_step(j, c: Carry, interval: Interval, params: Params, loop: Loop) -> Carry:
    """Plant step j of a control interval: actuate, accumulate, integrate, check."""
    cfg = loop.settings
    dt = interval.dt
    t = interval.t0 + j * dt
    # The carry's status already holds the check of the state entering this step (made at
    # the end of the previous one), so ``alive`` is a buffer every output reads; a check
    # computed here would be recomputed inside each of the ~60 outputs' fusions.
    alive = ~c.status.diverged
    step_ref = loop.references.at_step(t, c.s, params)
    params = plant_params(loop, t, params)
    rotors, inp = actuate(loop, c.rotors, interval.w_cmd, t, params, dt)
    if cfg.substeps == 1:
        rj = interval.r
    else:
        rj = loop.references.between_samples(t, interval.r, step_ref, params)
    y, _ = channel_outputs(c.s)
    u = Channels(inp.u1, inp.u2, inp.u3, inp.u4)
    if not cfg.guard_nonfinite:
        # traced before the RK4 step: the trace order steers XLA's fusion and so the rounding
        # of the backward pass, and the committed tuning reports depend on it
        # (benchmarks/README.md, item 18)
        acc = accumulate(c.acc, rj, y, u, t, dt, alive)
        taken = alive
    s_new = integrate(loop, t, c.s, inp, params, c.env, dt, rotors)
    if cfg.guard_nonfinite:
        s_new, acc, taken = guarded_update(alive, s_new, c.acc, rj, y, u, t, dt)
    peak = jnp.maximum(jnp.maximum(rotors.w1, rotors.w2), jnp.maximum(rotors.w3, rotors.w4))
    refs = loop.references.track(c.refs, step_ref, t, dt, taken)
    s_next = freeze(taken, s_new, c.s)
    status = check_failure(loop, c.status, s_next, t + dt, params)
    if cfg.guard_nonfinite:
        status = fail(status, alive & ~taken, t + dt, int(Reason.NON_FINITE), nonfinite_mask(s_new))
    return c._replace(
        s=s_next,
        rotors=freeze(taken, rotors, c.rotors),
        Wr=jnp.where(taken, inp.Wr, c.Wr),
        acc=acc,
        peak_w=jnp.where(taken, jnp.maximum(c.peak_w, peak), c.peak_w),
        status=status,
        refs=refs,
    )
