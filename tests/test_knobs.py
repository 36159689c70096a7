"""Robustness knobs: external disturbance and measurement noise."""

import numpy as np
import pytest

from jaxquad.environment.disturbance import wave_wrench
from jaxquad.physics.dynamics import vector_field
from jaxquad.physics.param_keys import with_values
from jaxquad.physics.params import Params
from jaxquad.physics.state import Input, State
from jaxquad.physics.vehicle import Plant
from jaxquad.sim.batch import simulate, simulate_batch
from jaxquad.sim.settings import Settings

S = Settings(T=1.0, dt=1e-3, x64=True)


def test_disturbance_enters_the_vector_field_as_force_over_mass_and_torque_over_inertia():
    p = Plant()
    d = with_values(
        Params(),
        {
            "disturbance.fz.const": 0.3,
            "disturbance.tx.amp": 0.02,
            "disturbance.tx.freq": 2.0,
            "disturbance.tx.phase": 0.5,
        },
    ).disturbance
    u = Input(p.m * p.g, 0.0, 0.0, 0.0, 0.0)
    t = 0.37
    base = vector_field(t, State(), u, p)
    dist = vector_field(t, State(), u, p, external=lambda tt, s: wave_wrench(d, tt))
    assert dist.dz - base.dz == pytest.approx(0.3 / p.m, rel=1e-12)
    assert dist.dphi - base.dphi == pytest.approx(
        0.02 * np.sin(2 * np.pi * 2.0 * t + 0.5) / p.Ixx, rel=1e-12
    )


def test_a_constant_push_is_rejected_by_the_integral_term_and_zero_leaves_the_loop_unchanged():
    base = simulate(Params(), S)
    zero = simulate(with_values(Params(), {"disturbance.fz.amp": 0.0}), S)
    assert float(zero.metrics.z.ISE) == float(base.metrics.z.ISE)
    pushed = simulate(
        with_values(Params(), {"disturbance.fz.const": -1.0}), Settings(T=5.0, dt=1e-3, x64=True)
    )
    assert not bool(pushed.diverged)
    assert abs(float(pushed.final_error.z)) < 0.02  # super-twisting absorbs a constant


def test_noise_is_reproducible_per_seed_and_independent_of_batch_position():
    # every noisy run is a batch of 6 (one compiled program); the clean run is the previous
    # test's program
    noisy = {"noise.phi": np.full(6, 1e-3), "noise.dphi": np.full(6, 1e-2)}
    a = np.asarray(simulate_batch(noisy, settings=S, seed=1).metrics.phi.ISE)
    b = np.asarray(simulate_batch(noisy, settings=S, seed=1).metrics.phi.ISE)
    c = np.asarray(simulate_batch(noisy, settings=S, seed=2).metrics.phi.ISE)
    clean = float(simulate(Params(), S).metrics.phi.ISE)
    np.testing.assert_array_equal(a, b)
    assert np.all(a != c)
    assert a[0] > clean  # variant 0 of seed 1 (noise can also lower a flight's ISE)
    assert len(set(a.tolist())) == 6  # each variant its own noise
    # variant 3's noise depends on (seed, 3) only: started at index 3, the same numbers
    shifted = simulate_batch(noisy, settings=S, seed=1, first_index=3)
    np.testing.assert_array_equal(a[3:], np.asarray(shifted.metrics.phi.ISE)[:3])


def test_negative_noise_std_is_refused():
    from jaxquad.errors import ConfigError

    with pytest.raises(ConfigError, match=r"noise.z: value -0.1 is out of range; allowed: >= 0"):
        simulate(with_values(Params(), {"noise.z": -0.1}), S)
