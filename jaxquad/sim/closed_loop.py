"""The closed loop in one ``lax.scan``: ZOH controller, mixer, RK4 plant, online indices.

One vehicle per call (:func:`rollout`); :mod:`jaxquad.sim.batch` validates, jits and vmaps it
(``simulate``, ``simulate_batch``), :mod:`jaxquad.sim.result` holds what it returns. The
parts of the loop (controller, references, sensor, environment) are plug-ins chosen by
:func:`jaxquad.sim.loop.make_loop`; the stages of a sample are in :mod:`jaxquad.sim.stages`.

Timeline of one control sample k (t_k = k dt_ctrl, SPEC 7):

1. the sensor gives the measured state; the reference strategy evaluates the references and
   their derivatives; the controller computes u with the residual rotor speed Wr of the
   previous interval;
2. the mixer turns u into rotor-speed commands (model l, b, d; clipped to [0, w_max]);
3. for each of the ``dt_ctrl/dt`` plant steps: the rotors move towards their commands
   (first-order lag, none by default), the realised thrust and torques are applied over one
   RK4 step, the indices add that step's terms, and the failure checks of SPEC 8 run;
4. the controller's state (super-twisting: the integral term w, explicit Euler over dt_ctrl),
   the reference's carry, the sensor's and the environment's states advance.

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

import jax
import jax.numpy as jnp

from jaxquad._xla.fusion import once
from jaxquad.control.base import Observation, Surrogate
from jaxquad.metrics import indices as ix
from jaxquad.physics.mixer import rpm
from jaxquad.physics.params import Params
from jaxquad.physics.state import Channels, channel_outputs
from jaxquad.sim.failure import Reason
from jaxquad.sim.loop import Carry, Loop, freeze, init_carry, make_loop
from jaxquad.sim.result import Result, Trajectory
from jaxquad.sim.settings import Settings
from jaxquad.sim.stages import (
    Interval,
    actuate,
    check_failure,
    mix,
    plant_params,
    plant_step,
    sense,
    wrench_function,
)
from jaxquad.stability import a_posteriori as stability


def _interval_inputs(carry: Carry, k, params: Params, loop: Loop, key):
    """Stages 1-2 of a sample: sense, references, control, mix.

    Returns:
        (seen state, sensor state, references (:class:`~jaxquad.references.base.Sampled`),
        controller output, the :class:`~jaxquad.sim.stages.Interval`).
    """
    cfg = loop.settings
    dtype = carry.s.x.dtype
    dt_c = jnp.asarray(cfg.dt_ctrl, dtype)
    t0 = k.astype(dtype) * dt_c
    seen, sensor_state = sense(loop, carry, k, params, key)
    sampled = loop.references.sample(t0, seen, carry.refs, params, dt_c)
    obs = Observation(seen, carry.Wr, sampled.r, sampled.dr, sampled.ddr)
    ctrl = loop.controller.step(
        carry.controller, obs, params, dt_c, Surrogate(cfg.smooth, params.eps)
    )
    u_cmd = Channels(*(once(v) for v in ctrl.u))
    interval = Interval(t0, jnp.asarray(cfg.dt, dtype), sampled.r, mix(u_cmd, params))
    return seen, sensor_state, sampled, ctrl, interval


def _advance(out: Carry, carry: Carry, sampled, ctrl, sensor_state, interval, k, params, loop, key):
    """Stage 4: the states that advance once per sample, frozen where the variant failed.

    Guarded: an interval that went non-finite advances nothing (the controller's next state
    and the input may be non-finite)."""
    cfg = loop.settings
    dt_c = jnp.asarray(cfg.dt_ctrl, carry.s.x.dtype)
    alive0 = ~carry.status.diverged
    advance = alive0
    if cfg.guard_nonfinite:
        advance = alive0 & (out.status.reason != int(Reason.NON_FINITE))
    out = out._replace(controller=freeze(advance, ctrl.state, carry.controller))
    # the filter of position references stops with the variant, also when a plant sub-step
    # inside the interval fails
    keep = alive0 & ~out.status.diverged
    out = out._replace(refs=loop.references.settle(out.refs, carry.refs, sampled, keep, dt_c))
    env = loop.environment
    env_next = () if env is None else env.update(carry.env, k, interval.t0, dt_c, params, key)
    # The sensor and the environment advance unfrozen: nothing of a failed variant reads
    # them again (its state, inputs and indices are frozen), a non-finite value in them stays
    # in that variant, and a select per leaf of a delay line or shaping filter cost ~10 % of
    # the realistic step (benchmarks/README.md, item 26).
    return out._replace(sensor=sensor_state, env=env_next), advance


def _stability_update(
    out: Carry, carry: Carry, t0, sampled, inp0, rotors0, advance, params, loop: Loop
):
    """Fold the sample's h, k and their rates into the (3.4) extrema (a posteriori)."""
    refs, z, dz = loop.references.flow(carry.refs, sampled, params)
    return out._replace(
        stab=stability.update(
            carry.stab,
            loop.controller,
            t0,
            carry.s,
            inp0,
            carry.Wr,
            params,
            refs,
            z,
            dz,
            loop.settings.aero_moment,
            advance,
            wrench_function(loop, carry.env, params, rotors0),
        )
    )


def control_sample(carry: Carry, k, params: Params, loop: Loop, record: bool, key=None):
    """Advance one control interval (steps 1-4 of the module docstring).

    Returns:
        (the carry at the next sample, the sample's :class:`Trajectory` record or None).
    """
    cfg = loop.settings
    seen, sensor_state, sampled, ctrl, interval = _interval_inputs(carry, k, params, loop, key)

    def step(j, c):
        return plant_step(j, c, interval, params, loop)

    out = step(0, carry) if cfg.substeps == 1 else jax.lax.fori_loop(0, cfg.substeps, step, carry)
    out, advance = _advance(out, carry, sampled, ctrl, sensor_state, interval, k, params, loop, key)
    if cfg.stability or record:  # the input of the interval's first plant step
        rotors0, inp0 = actuate(
            loop,
            carry.rotors,
            interval.w_cmd,
            interval.t0,
            plant_params(loop, interval.t0, params),
            interval.dt,
            once=lambda v: v,  # read once: by the record or the (3.4) update
        )
    if cfg.stability:
        out = _stability_update(
            out, carry, interval.t0, sampled, inp0, rotors0, advance, params, loop
        )
    if not record:
        return out, None
    rec = Trajectory(
        t=interval.t0,
        s=carry.s,
        r=sampled.r,
        u=Channels(inp0.u1, inp0.u2, inp0.u3, inp0.u4),
        sigma=ctrl.diagnostics,
        w=rotors0,
        path=loop.references.path(interval.t0, params),
    )
    return out, rec


def rollout(params: Params, settings: Settings, key=None) -> Result:
    """Simulate one vehicle over [0, T] (pure function: jit, vmap, grad it freely).

    Args:
        params: parameter tree (scalar leaves). Leaves must already have the dtype wanted.
        settings: static settings.
        key: PRNG key (``jax.random.PRNGKey``) of this variant's random parts (measurement
            noise); needed only when ``settings.noise`` is on.

    Returns:
        :class:`Result` with scalar leaves (and a trajectory if ``record_every > 0``).
    """
    return run_loop(params, make_loop(settings), key)


def run_loop(params: Params, loop: Loop, key=None) -> Result:
    """:func:`rollout` for a loop given part by part (:class:`~jaxquad.sim.loop.Loop`): how
    a controller, sensor or environment that is not registered runs, unchanged loop."""
    cfg = loop.settings
    carry = start_carry(params, loop, key)
    ks = jnp.arange(cfg.n_ctrl, dtype=jnp.int32)
    record = cfg.record_every > 0
    step = functools.partial(control_sample, params=params, loop=loop, record=record, key=key)
    if record:
        carry, traj = _scan_recorded(step, carry, ks, cfg)
    elif cfg.checkpoint_every:
        carry, traj = _scan_checkpointed(step, carry, ks, cfg), None
    else:
        carry, traj = run_samples(carry, ks, params, loop, key), None
    return _finish(carry, params, loop, traj)


def start_carry(params: Params, loop: Loop, key=None) -> Carry:
    """The carry at t = 0, its initial state checked: what :func:`run_samples` takes."""
    cfg = loop.settings
    if (cfg.noise or cfg.wind) and key is None:
        raise ValueError("settings.noise and settings.wind need a PRNG key")
    if cfg.x64 and not jax.config.jax_enable_x64:
        raise ValueError(
            "settings.x64 needs float64 enabled: call rollout inside `with jaxquad.float64():` "
            "(simulate and simulate_batch do this themselves)"
        )
    dtype = jnp.float64 if cfg.x64 else jnp.float32
    carry = init_carry(params, dtype, loop, key)
    # the initial state is checked here, every later one at the end of the step making it
    return carry._replace(
        status=check_failure(loop, carry.status, carry.s, jnp.zeros((), dtype), params)
    )


def run_samples(carry: Carry, ks, params: Params, loop: Loop, key=None) -> Carry:
    """The carry after the control samples ``ks`` (int32, consecutive), no trajectory kept.

    ``run_samples(run_samples(c, ks[:j]), ks[j:])`` is ``run_samples(c, ks)``: a long horizon may run
    in segments, its carry handed from one compiled call to the next
    (:func:`jaxquad.sim.batch.simulate_batch`)."""
    step = functools.partial(control_sample, params=params, loop=loop, record=False, key=key)
    return jax.lax.scan(step, carry, ks, unroll=loop.settings.unroll)[0]


def finish(carry: Carry, params: Params, loop: Loop) -> Result:
    """The :class:`Result` of a final carry of :func:`run_samples` (no trajectory)."""
    return _finish(carry, params, loop, None)


def _scan_checkpointed(step, carry: Carry, ks, cfg: Settings) -> Carry:
    """The scan for gradients, in checkpointed blocks of ``checkpoint_every`` samples.

    Reverse mode stores one carry per block and recomputes inside a block: memory ~ (n/b + b)
    carries instead of n (b = checkpoint_every; sqrt(n) is best). Inside a block each step is
    rematerialised too, so the backward pass stores one carry per step instead of the step's
    hundreds of intermediates, whose writing dominated the gradient (benchmarks/README.md,
    item 5).
    """
    remat_step = jax.checkpoint(step, prevent_cse=False)

    @jax.checkpoint
    def block(c, kb):
        if cfg.truncate_gradient:
            # Truncated backpropagation: a chattering loop's sensitivities grow without bound
            # over many samples (measured 1e107 after 1 s under the paper law), so the
            # gradient follows the gains through each block only, not across blocks.
            c = c._replace(
                s=jax.lax.stop_gradient(c.s),
                controller=jax.lax.stop_gradient(c.controller),
                rotors=jax.lax.stop_gradient(c.rotors),
                Wr=jax.lax.stop_gradient(c.Wr),
            )
        return jax.lax.scan(remat_step, c, kb, unroll=cfg.unroll)[0], None

    return jax.lax.scan(block, carry, ks.reshape(-1, cfg.checkpoint_every))[0]


def _scan_recorded(step, carry: Carry, ks, cfg: Settings):
    """The scan that keeps one :class:`Trajectory` record every ``record_every`` samples."""

    def block(c, kb):
        c, recs = jax.lax.scan(step, c, kb, unroll=cfg.unroll)
        return c, jax.tree.map(lambda a: a[0], recs)

    return jax.lax.scan(block, carry, ks.reshape(-1, cfg.record_every))


def _finish(carry: Carry, params: Params, loop: Loop, traj) -> Result:
    """The run's :class:`Result` from its final carry (and trajectory, if recorded)."""
    T = loop.settings.T
    metrics = Channels(*(ix.finalize_channel(a, T) for a in carry.acc))
    t_end = jnp.where(
        carry.status.diverged, carry.status.t_diverged, jnp.asarray(T, carry.s.x.dtype)
    )
    y_end, _ = channel_outputs(carry.s)
    r_end, extra = loop.references.finish(carry.refs, t_end, carry.s, params, T)
    final_error = Channels(*(ri - yi for ri, yi in zip(r_end, y_end)))
    nonfinite = carry.status.nonfinite
    return Result(
        metrics=metrics,
        peak_rpm=rpm(carry.peak_w),
        diverged=carry.status.diverged,
        t_diverged=carry.status.t_diverged,
        reason=carry.status.reason,
        nonfinite=carry.status.reason * 0 if nonfinite is None else nonfinite,
        final_error=final_error,
        final_state=carry.s,
        trajectory=traj,
        stability=carry.stab,
        final_rotors=carry.rotors,
        **extra,
    )
