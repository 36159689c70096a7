"""The reference strategy interface: how the closed loop gets its references.

A strategy is a frozen dataclass (static: part of the compiled loop). The closed loop
(:mod:`jaxquad.sim.closed_loop`) calls only these methods, never branches on the kind of
reference:

* ``init(params, dtype)`` -> its typed carry; ``initial_state(s0, params)`` -> State at t = 0;
* ``sample(t, seen, carry, params, dt)`` -> :class:`Sampled`: the four channels' references
  and derivatives at the control sample at time t, from the measured state ``seen``, and
  what ``settle`` needs at the end of the interval of dt [s];
* per plant step: ``at_step(t, s, params)`` (what the step needs of the reference, computed
  from the state entering it), ``between_samples(t, r, step_ref, params)`` (the channels'
  references inside a control interval), ``track(carry, step_ref, t, dt, taken)`` (extra
  tracking indices) and ``violation(s, t, params)`` (a failure of its own, or None);
* ``settle(carry_out, carry_in, sampled, keep, dt)``: the carry at the end of the sample;
* ``finish(carry, t_end, s, params, T)`` -> (channel references at t_end, extra Result
  fields; T: the horizon [s]);
* ``flow(carry, sampled, params)`` -> (references as a function of (t, s, z), z, dz/dt): for
  the stability analysis, which differentiates the references along the flow;
* ``path(t, params)``: the position reference recorded in trajectories (None for angles).

Implementations: :class:`jaxquad.references.angles.AngleReferences` (the channels directly,
nothing carried) and :class:`jaxquad.references.position.PositionReferences` (the outer loop).
"""

from __future__ import annotations

from typing import Any, NamedTuple

from jaxquad.physics.state import Channels


class Sampled(NamedTuple):
    """References at one control sample: r, dr, ddr of the four channels, and ``pending``:
    what the strategy's ``settle`` needs at the end of the sample (None if nothing)."""

    r: Channels
    dr: Channels
    ddr: Channels
    pending: Any = None
