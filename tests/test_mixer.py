"""Mixer: inverse of the forward map, rotor limits, motor lag."""

import numpy as np

from jaxquad.physics.mixer import forces_from_inputs, motor_lag, realised_input, rotor_commands
from jaxquad.physics.state import Channels, Rotors
from jaxquad.physics.vehicle import Model, Plant


def test_round_trip_inputs_to_speeds_to_inputs():
    v = Model()
    u = Channels(6.0, 0.3, -0.2, 0.004)
    got = realised_input(rotor_commands(u, v, np.inf), v)
    assert np.allclose([got.u1, got.u2, got.u3, got.u4], list(u), rtol=1e-12, atol=0)


def test_forward_map_by_hand():
    v = Model()
    F = forces_from_inputs(Channels(4.0, 0.5, -0.25, 0.0), v)
    # u2 = l (F4 - F2), u3 = l (F3 - F1), u4 = c (F1 - F2 + F3 - F4)
    assert np.isclose(sum(F), 4.0)
    assert np.isclose(v.l * (F[3] - F[1]), 0.5)
    assert np.isclose(v.l * (F[2] - F[0]), -0.25)
    assert np.isclose(F[0] - F[1] + F[2] - F[3], 0.0)


def test_speed_limit_and_negative_force_are_clipped():
    v = Model()
    w = rotor_commands(Channels(400.0, 30.0, 0.0, 0.0), v, 600.0)
    assert max(w) == 600.0
    w = rotor_commands(Channels(1.0, 3.0, 0.0, 0.0), v, np.inf)  # F2 < 0 requested
    assert w.w2 == 0.0
    Wr = realised_input(Rotors(1.0, 2.0, 3.0, 5.0), Plant()).Wr
    assert Wr == 1.0 - 2.0 + 3.0 - 5.0


def test_motor_lag_is_exact_first_order_and_zero_tau_is_instant():
    w0, cmd = Rotors(100.0, 100.0, 100.0, 100.0), Rotors(200.0, 50.0, 100.0, 0.0)
    assert motor_lag(w0, cmd, 0.0, 1e-3) == cmd
    got = motor_lag(w0, cmd, 0.02, 1e-3)
    want = [c + np.exp(-1e-3 / 0.02) * (100.0 - c) for c in cmd]
    assert np.allclose(list(got), want, rtol=1e-14)
