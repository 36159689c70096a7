"""The loop's plug-in points: a controller, an environment and a sensor written outside the
package run through the unchanged loop, and agree with an equivalent built-in configuration.

Each comparison is an identity of the closed loop, not a stored number: scaling the paper
law's input by 2 is the paper law with lambda and alpha doubled (u_max infinite); a sensor
bias b on phi under the paper law (which uses no model) is a step reference shifted by -b; an
environment that switches a constant force off at a sample is the built-in constant force up
to that time.
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxquad import Params, Settings, float64, simulate, with_values
from jaxquad.control import registry
from jaxquad.control.paper import PaperSuperTwisting
from jaxquad.environment.base import Wrench
from jaxquad.physics.state import Channels
from jaxquad.sim.batch import cast
from jaxquad.sim.closed_loop import run_loop
from jaxquad.sim.loop import make_loop
from tests.trees import assert_trees_equal

S = Settings(T=0.5, dt=1e-3, x64=True, law="paper")


@dataclasses.dataclass(frozen=True)
class DoubledPaper(PaperSuperTwisting):
    """u = -2 v: a new law by subclassing, registered under a new name."""

    def input(self, v, obs, c, model) -> Channels:
        return Channels(*(-2.0 * vi for vi in v))


def _run(params: Params, loop):
    with float64():
        return jax.jit(lambda p: run_loop(p, loop))(cast(params, loop.settings))


def test_a_registered_controller_runs_by_name_and_matches_the_law_it_rescales(monkeypatch):
    monkeypatch.setitem(registry.CONTROLLERS, "paper-x2", DoubledPaper)
    doubled = simulate(Params(), dataclasses.replace(S, law="paper-x2"))
    scaled = {}
    for ch in ("z", "phi", "theta", "psi"):
        g = getattr(Params().gains, ch)
        scaled |= {f"gains.{ch}.lambda": 2.0 * g.lam, f"gains.{ch}.alpha": 2.0 * g.alpha}
    paper = simulate(with_values(Params(), scaled), S)
    assert_trees_equal(doubled.metrics, paper.metrics)
    assert_trees_equal(doubled.final_state, paper.final_state)
    assert float(doubled.metrics.phi.ISE) > 0


@dataclasses.dataclass(frozen=True)
class BiasedPhi:
    """A sensor that adds a fixed bias [rad] to the measured roll angle."""

    bias: float

    def init(self, params, dtype):
        return ()

    def measure(self, state, s, k, params, key):
        return s._replace(phi=s.phi + self.bias), state


def test_a_sensor_plug_in_biases_what_the_controller_sees():
    # the smooth surrogate law over a short horizon: the sampled loop with clipped rotors
    # amplifies the rounding difference of (r - b) - y and r - (y + b) by ~1e6 in 50 ms
    settings = dataclasses.replace(S, T=0.05, reference="step", smooth=True, record_every=1)
    b, phi_ref = 0.02, 0.1
    loop = dataclasses.replace(make_loop(settings), sensor=BiasedPhi(b))
    biased = _run(with_values(Params(), {"ref.phi": phi_ref}), loop)
    shifted = simulate(with_values(Params(), {"ref.phi": phi_ref - b}), settings)
    unbiased = simulate(with_values(Params(), {"ref.phi": phi_ref}), settings)
    got, want = np.asarray(biased.trajectory.s), np.asarray(shifted.trajectory.s)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
    assert np.abs(got - np.asarray(unbiased.trajectory.s)).max() > 1e-4


@dataclasses.dataclass(frozen=True)
class ForceUntil:
    """A constant vertical force [N] that stops at control sample ``k_off``; its state is the
    number of samples elapsed (advanced by ``update``)."""

    force: float
    k_off: int

    def init(self, params, key, dtype):
        return jnp.zeros((), dtype)

    def update(self, state, k, t, dt, params, key):
        return state + 1.0

    def wrench(self, t, s, state, params) -> Wrench:
        z = jnp.zeros_like(t)
        fz = jnp.where(state < self.k_off, self.force + z, z)
        return Wrench(z, z, fz, z, z, z)


@pytest.mark.parametrize("force", [0.3])
def test_an_environment_with_state_matches_the_built_in_force_until_it_switches_off(force):
    settings = dataclasses.replace(S, T=0.4, record_every=1, disturbance=True)
    loop = dataclasses.replace(make_loop(settings), environment=ForceUntil(force, k_off=200))
    switched = _run(Params(), loop)
    constant = simulate(
        with_values(Params(), {"disturbance.fz.const": force}),
        dataclasses.replace(S, T=0.2),
    )
    at_off = jax.tree.map(lambda a: a[200], switched.trajectory.s)
    np.testing.assert_allclose(np.asarray(at_off), np.asarray(constant.final_state), rtol=1e-12)
    # after the switch the force is gone: the state departs from the forced run's
    forced = simulate(
        with_values(Params(), {"disturbance.fz.const": force}), dataclasses.replace(S, T=0.4)
    )
    assert abs(float(switched.final_state.z) - float(forced.final_state.z)) > 1e-6
