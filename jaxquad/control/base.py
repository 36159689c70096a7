"""The controller interface: what the closed loop needs from a control law.

A controller is a frozen dataclass (static, hashable: it is part of the compiled loop) with
four methods, all pure and written for one vehicle:

* ``gains(params)``: the pytree of gain leaves it reads from :class:`~jaxquad.physics.params.Params`
  (so ``--set``, sweeps and ``jaxquad tune`` address them like any leaf);
* ``init(params, dtype)``: its state at t = 0 (a pytree of scalars; ``()`` if it has none);
* ``step(state, obs, params, dt, surrogate)``: one control sample. ``dt`` is the controller's
  sample time [s], so a discrete-time law knows its own period; ``surrogate`` says whether to
  evaluate the true law or its smooth surrogate for gradients (:class:`Surrogate`). Returns
  :class:`ControlOutput`: the commanded inputs, the state at the next sample and diagnostics
  (the sliding variables, or whatever the law exposes to trajectories);
* ``closed_loop(plant_terms, model_terms)`` (optional): the normalised channel
  ``dsigma = h + k v`` the stability analysis of condition (3.4) needs, or ``None`` where that
  theory does not apply to the law.

Adding a controller is adding a module in this package and one entry in
:mod:`jaxquad.control.registry`; the loop (:mod:`jaxquad.sim.closed_loop`) does not change.
"""

from __future__ import annotations

from typing import Any, NamedTuple

from jaxquad.physics.state import Channels, State


class Surrogate(NamedTuple):
    """Which law a controller evaluates (SPEC 6).

    Attributes:
        mode: ``False`` the true law; ``True`` the smooth surrogate of width ``eps``;
            ``"straight-through"`` the true law's values with the surrogate's derivatives.
        eps: width of the surrogate (units of the sliding variable); unused when mode is False.
    """

    mode: bool | str = False
    eps: Any = None


class Observation(NamedTuple):
    """What the controller sees at one sample.

    Attributes:
        s: measured state. Wr: residual rotor speed of the previous control interval [rad/s].
        r, dr, ddr: references of the four channels and their first two time derivatives.
    """

    s: State
    Wr: Any
    r: Channels
    dr: Channels
    ddr: Channels


class ControlOutput(NamedTuple):
    """One control sample's result.

    Attributes:
        u: commanded thrust u1 [N] and torques u2..u4 [N m], as :class:`Channels` (z, phi,
            theta, psi).
        state: the controller's state at the next sample (same structure as ``init``).
        diagnostics: per-channel signals recorded in trajectories (the sliding variables for
            sliding-mode laws), as :class:`Channels`.
    """

    u: Channels
    state: Any
    diagnostics: Channels
