"""Reference signals for the four channels and their derivatives (SPEC 8).

A reference is a function ``r(t, ref) -> Channels`` of time [s] and the set-point leaves
``ref`` (:class:`~jaxquad.physics.params.RefParams`). Its first and second time derivatives come
from the function itself by forward-mode automatic differentiation, never from hand-typed
formulas, so a new reference needs only its values.

* ``attitude`` (eq 3.17): z_d = 0.5 + t; phi_d = theta_d = psi_d = 0.174 sin t.
* ``hover``: z_d = ref.z, level, psi_d = 0 (constant).
* ``step``: constant set-points (ref.z, ref.phi, ref.theta, ref.psi) from t = 0.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import jax.numpy as jnp

from jaxquad.physics.params import RefParams
from jaxquad.physics.state import Channels, channel_outputs
from jaxquad.references import step_response
from jaxquad.references.base import Sampled
from jaxquad.references.derivatives import with_derivatives as time_derivatives


def attitude(t, ref: RefParams) -> Channels:
    """Eq 3.17: altitude ramp and 0.174 rad sinusoids on the three angles."""
    del ref
    a = 0.174 * jnp.sin(t)
    return Channels(z=0.5 + t, phi=a, theta=a, psi=a)


def hover(t, ref: RefParams) -> Channels:
    """Hold altitude ``ref.z`` [m], level, heading 0."""
    zero = 0.0 * t
    return Channels(z=ref.z + zero, phi=zero, theta=zero, psi=zero)


def step(t, ref: RefParams) -> Channels:
    """Constant set-points ``ref.z`` [m], ``ref.phi``, ``ref.theta``, ``ref.psi`` [rad]."""
    zero = 0.0 * t
    return Channels(z=ref.z + zero, phi=ref.phi + zero, theta=ref.theta + zero, psi=ref.psi + zero)


def helix_literal(t, ref: RefParams) -> Channels:
    """Eq 3.18 as printed: metres fed to *angle* references (phi_d = 4 sin t, psi_d = 5 cos t,
    z_d = 2 + t). Leaves the angle bounds (2.1) at once: a labelled reproduction only."""
    zero = 0.0 * t
    return Channels(z=2.0 + t, phi=4.0 * jnp.sin(t), theta=zero, psi=5.0 * jnp.cos(t))


def oblique_helix_literal(t, ref: RefParams) -> Channels:
    """Eq 3.19 as printed: theta_d = 5 t, psi_d = 5 cos t, z_d = t (leaves (2.1))."""
    zero = 0.0 * t
    return Channels(z=t, phi=zero, theta=5.0 * t, psi=5.0 * jnp.cos(t))


REFERENCES: dict[str, Callable] = {
    "attitude": attitude,
    "hover": hover,
    "step": step,
    "helix-literal": helix_literal,
    "oblique-helix-literal": oblique_helix_literal,
}


def with_derivatives(kind: str, t, ref: RefParams):
    """Reference value and its first two time derivatives at time t.

    Args:
        kind: a name in :data:`REFERENCES` (static).
        t: time [s], scalar.
        ref: set-point leaves.

    Returns:
        (r, dr, ddr): three :class:`Channels`.
    """
    fn = REFERENCES[kind]
    return time_derivatives(lambda tt: fn(tt, ref), t)


#: References that step at t = 0 from the initial state to constant set-points: their
#: channels also get the step-response indices (:mod:`jaxquad.references.step_response`).
STEP_REFERENCES = ("step", "hover")


@dataclass(frozen=True)
class AngleReferences:
    """References given directly for the four channels (``Settings.reference`` in
    :data:`REFERENCES`): the reference strategy of :mod:`jaxquad.references.base`
    interface with no failure of its own; a step reference (:data:`STEP_REFERENCES`)
    carries the step-response indices of its channels, the others nothing.

    Attributes:
        kind: the reference's name. dt: the plant step [s] (the settling time's resolution).
    """

    kind: str
    dt: float = 1e-3

    @property
    def steps(self) -> bool:
        return self.kind in STEP_REFERENCES

    def init(self, params, dtype):
        return step_response.init_channels(params, dtype) if self.steps else ()

    def initial_state(self, s0, params):
        return s0

    def sample(self, t, seen, carry, params, dt):
        return Sampled(*with_derivatives(self.kind, t, params.ref))

    def at_step(self, t, s, params):
        """A step reference: the references and outputs at the step's start."""
        if not self.steps:
            return None
        return REFERENCES[self.kind](t, params.ref), channel_outputs(s)[0]

    def between_samples(self, t, r, step_ref, params) -> Channels:
        """The reference function itself, at the plant step's time."""
        return REFERENCES[self.kind](t, params.ref)

    def track(self, carry, step_ref, t, dt, taken):
        if not self.steps:
            return carry
        r, y = step_ref
        return Channels(
            *(step_response.update_step(a, ri, yi, t, taken) for a, ri, yi in zip(carry, r, y))
        )

    def violation(self, s, t, params):
        return None

    def settle(self, out, before, sampled, keep, dt):
        return out

    def finish(self, carry, t_end, s, params, T):
        r_end = REFERENCES[self.kind](t_end, params.ref)
        if not self.steps:
            return r_end, {}
        t_last = T - self.dt
        flew = t_end >= T - 0.5 * self.dt
        indices = Channels(
            *(
                step_response.finish_step(a, ri, self.dt, t_last, flew)
                for a, ri in zip(carry, r_end)
            )
        )
        return r_end, {"step_response": indices}

    def flow(self, carry, sampled, params):
        def refs(t, st, z):
            return with_derivatives(self.kind, t, params.ref)

        return refs, (), ()

    def path(self, t, params):
        return None
