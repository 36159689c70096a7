"""The aerodynamic wrench of the airspeed (issue 30, item 2) against an independent numpy
implementation of RotorPy's lumped model (its matrix form: hat maps, the rotor geometry as
an array, scipy's rotation), term by term on random states and winds; its derivatives
against finite differences; its invariants (still air and no rotation: no wrench; the
rotors' mirror symmetries); and in flight: zero coefficients leave the loop as it was, and
a horizontal wind reaches the attitude channels only through non-zero coefficients."""

import jax
import jax.numpy as jnp
import numpy as np
from scipy.spatial.transform import Rotation

from jaxquad.physics import aerodynamics
from jaxquad.physics.aero_params import Aero
from jaxquad.physics.mixer import realised_input
from jaxquad.physics.param_keys import with_values
from jaxquad.physics.params import Params
from jaxquad.physics.state import Rotors, State
from jaxquad.physics.vehicle import Plant
from jaxquad.sim.batch import variant_keys
from jaxquad.sim.closed_loop import rollout
from jaxquad.sim.features import features_for_keys, with_features
from jaxquad.sim.inert import inert_keys
from jaxquad.sim.settings import Settings

COEFFICIENTS = ("c_Dx", "c_Dy", "c_Dz", "k_d", "k_z", "k_flap")
#: RotorPy's AscTec Hummingbird (hummingbird_params.py), with a flapping coefficient of the
#: same order as k_d (both RotorPy sets have k_flap = 0)
HUMMINGBIRD = dict(c_Dx=0.5e-2, c_Dy=0.5e-2, c_Dz=1e-2, k_d=1.19e-4, k_z=2.32e-4, k_flap=1e-4)
#: rotor i's position / l, from the "+" mixer: u2 = l (F4 - F2), u3 = l (F3 - F1)
GEOMETRY = np.array([[1.0, 0, 0], [0, -1.0, 0], [-1.0, 0, 0], [0, 1.0, 0]])


# ----------------------------------------------------------------------------- reference
def reference_wrench(s, w, air, l, c):
    """RotorPy's ``compute_body_wrench`` (aerodynamic terms), typed independently: world
    force and body moment for state vector s (12, SPEC order), rotor speeds w (4,), air (3,)."""
    phi, theta, psi = s[3:6]
    R = Rotation.from_euler("ZYX", [psi, theta, phi]).as_matrix()  # Rz Ry Rx
    va = R.T @ (s[6:9] - air)
    omega = s[9:12]
    r = l * GEOMETRY  # (4, 3)
    local = va[:, None] + np.cross(omega, r).T  # (3, 4): airspeed of each hub
    D = -np.linalg.norm(va) * np.diag([c["c_Dx"], c["c_Dy"], c["c_Dz"]]) @ va
    H = -w * (np.diag([c["k_d"], c["k_d"], c["k_z"]]) @ local)
    M_flap = -c["k_flap"] * w * np.cross(local.T, [0.0, 0.0, 1.0]).T
    F = D + H.sum(axis=1)
    M = np.cross(r, H.T).sum(axis=0) + M_flap.sum(axis=1)
    return R @ F, M


def _wrench(s, w, air, l, a):
    # frame 0: the "+" of GEOMETRY (the X frame's: tests/test_x_frame.py)
    hm = aerodynamics.hub_moments(Rotors(*w), 0.0, l)
    force, moment = aerodynamics.wrench(State(*s), hm, tuple(air), Aero(*a))
    return jnp.array([*force, *moment])


#: one compiled program for every batch of random cases below (float64: conftest's x64)
WRENCH = jax.jit(jax.vmap(_wrench))
JACOBIAN = jax.jit(jax.jacrev(_wrench, argnums=(0, 1, 2, 4)))


def _cases(n, seed, l=0.17):
    """n random states (attitudes within 1 rad, velocities and winds up to 10 m/s, rates up
    to 3 rad/s), rotor speeds 300..900 rad/s, arm l."""
    rng = np.random.default_rng(seed)
    s = np.concatenate(
        [rng.normal(size=(n, 3)), rng.uniform(-1, 1, (n, 3)), rng.uniform(-10, 10, (n, 3)),
         rng.uniform(-3, 3, (n, 3))], axis=1)  # fmt: skip
    return s, rng.uniform(300, 900, (n, 4)), rng.uniform(-10, 10, (n, 3)), np.full(n, l)


def _ours(s, w, air, l, coefficients):
    a = np.broadcast_to(np.array([coefficients[k] for k in COEFFICIENTS]), (len(s), 6))
    return np.asarray(WRENCH(s, w, air, l, a))


def _theirs(s, w, air, l, coefficients):
    return np.array([np.concatenate(reference_wrench(*x, coefficients)) for x in zip(s, w, air, l)])


# ----------------------------------------------------------------------------- closed forms
def test_the_rotor_positions_are_those_of_the_mixer():
    p = Plant()
    w = Rotors(600.0, 610.0, 620.0, 640.0)
    u = realised_input(w, p)
    thrust = np.array([[0.0, 0.0, p.b * wi**2] for wi in w])
    torque = np.cross(p.l * GEOMETRY, thrust).sum(axis=0)
    np.testing.assert_allclose(torque[:2], [float(u.u2), float(u.u3)], rtol=1e-12)


def test_each_term_and_all_together_match_rotorpy_on_random_states_and_winds():
    s, w, air, l = _cases(64, seed=1)
    for name in COEFFICIENTS:  # one term at a time, then every term together
        only = {k: (HUMMINGBIRD[k] if k == name else 0.0) for k in COEFFICIENTS}
        got, expect = _ours(s, w, air, l, only), _theirs(s, w, air, l, only)
        assert np.abs(expect).max() > 1e-3, name  # the term does something here
        np.testing.assert_allclose(got, expect, rtol=1e-10, atol=1e-12 * np.abs(expect).max())
    got, expect = _ours(s, w, air, l, HUMMINGBIRD), _theirs(s, w, air, l, HUMMINGBIRD)
    np.testing.assert_allclose(got, expect, rtol=1e-10, atol=1e-13)


def test_closed_form_at_a_given_airspeed_attitude_and_rotor_speed():
    # level, 5 m/s headwind along world x, hovering at rest, equal rotors at 500 rad/s:
    # v_a = (5, 0, 0); D = -5 c_Dx 5; H = -4 * 500 k_d 5; flapping about y: +k_flap 4 500 5
    s = np.zeros((1, 12))
    air = np.array([[-5.0, 0.0, 0.0]])
    got = _ours(s, np.full((1, 4), 500.0), air, np.array([0.17]), HUMMINGBIRD)[0]
    c = HUMMINGBIRD
    expect = [-25 * c["c_Dx"] - 10000 * c["k_d"], 0, 0, 0, 10000 * c["k_flap"], 0]
    np.testing.assert_allclose(got, expect, rtol=1e-12, atol=1e-15)
    # yawed by 90 degrees the same wind comes from body +y: v_a = (0, -5, 0), the body force
    # along +y, which is world -x again (c_Dy = c_Dx); flapping now rolls: -k_flap A_y about x
    s[0, 5] = np.pi / 2
    got = _ours(s, np.full((1, 4), 500.0), air, np.array([0.17]), HUMMINGBIRD)[0]
    expect = [-25 * c["c_Dy"] - 10000 * c["k_d"], 0, 0, 10000 * c["k_flap"], 0, 0]
    np.testing.assert_allclose(got, expect, rtol=1e-12, atol=1e-15)


# ----------------------------------------------------------------------------- derivatives
def test_the_derivatives_match_finite_differences_and_are_finite_at_rest():
    s, w, air, l = _cases(3, seed=2)
    a = np.array([HUMMINGBIRD[k] for k in COEFFICIENTS])
    for x in zip(s, w, air, l):
        jac = [np.asarray(j) for j in JACOBIAN(*x[:3], x[3], a)]
        args = [x[0], x[1], x[2], a]
        for i, j in enumerate(jac):
            for col in range(args[i].size):
                h = 1e-6 * max(1.0, abs(args[i][col]))
                up, down = [v.copy() for v in args], [v.copy() for v in args]
                up[i][col] += h
                down[i][col] -= h
                coefficients_up = dict(zip(COEFFICIENTS, up[3]))
                coefficients_down = dict(zip(COEFFICIENTS, down[3]))
                fd = (
                    np.concatenate(reference_wrench(*up[:3], x[3], coefficients_up))
                    - np.concatenate(reference_wrench(*down[:3], x[3], coefficients_down))
                ) / (2 * h)
                np.testing.assert_allclose(j[:, col], fd, rtol=1e-6, atol=1e-9)
    # at rest in still air |v_a| v_a has derivative 0, not NaN (a rollout starts there)
    jac = JACOBIAN(np.zeros(12), np.full(4, 500.0), np.zeros(3), 0.17, a)
    assert all(np.isfinite(np.asarray(j)).all() for j in jac)
    # there only the rotors' drag is linear in the velocity: dF/dv = -sum(w) diag(k_d, k_d, k_z)
    c = HUMMINGBIRD
    expect = -2000.0 * np.diag([c["k_d"], c["k_d"], c["k_z"]])
    np.testing.assert_allclose(np.asarray(jac[0])[:3, 6:9], expect, rtol=1e-12, atol=1e-18)


# ----------------------------------------------------------------------------- invariants
def test_still_air_and_no_rotation_give_no_wrench_whatever_the_attitude():
    s, w, air, l = _cases(16, seed=3)
    s[:, 9:12] = 0.0
    air = s[:, 6:9].copy()  # the vehicle moves with the air
    np.testing.assert_array_equal(np.abs(_ours(s, w, air, l, HUMMINGBIRD)), 0.0)


def _mirror_y(s, w, air):
    """The same flight mirrored in the body x-z plane (level, yaw 0): y -> -y swaps rotors
    2 and 4; velocities (u, -v, w), rates (-p, q, -r)."""
    s, air = s.copy(), air.copy()
    s[:, [7, 9, 11]] *= -1
    air[:, 1] *= -1
    return s, w[:, [0, 3, 2, 1]], air


def _mirror_x(s, w, air):
    """Mirrored in the body y-z plane: x -> -x swaps rotors 1 and 3; (-u, v, w), (p, -q, -r)."""
    s, air = s.copy(), air.copy()
    s[:, [6, 10, 11]] *= -1
    air[:, 0] *= -1
    return s, w[:, [2, 1, 0, 3]], air


def test_mirroring_the_airspeed_mirrors_the_wrench():
    s, w, air, l = _cases(32, seed=4)
    s[:, 3:6] = 0.0  # level, yaw 0: the body's mirror planes are the world's
    base = _ours(s, w, air, l, HUMMINGBIRD)
    # a force is a vector (its mirrored component flips), a moment a pseudovector (the
    # other two flip)
    for mirror, sign in ((_mirror_y, [1, -1, 1, -1, 1, -1]), (_mirror_x, [-1, 1, 1, 1, -1, -1])):
        got = _ours(*mirror(s, w, air), l, HUMMINGBIRD)
        np.testing.assert_allclose(got, base * np.array(sign), rtol=1e-12, atol=1e-14)


def test_equal_rotors_and_a_forward_airspeed_give_no_roll_yaw_or_side_force():
    s, w, air, l = _cases(8, seed=5)
    s[:, 3:6] = 0.0
    s[:, 9:12] = 0.0
    air[:, 1] = s[:, 7]  # airspeed in the body x-z plane only
    w[:] = w[:, :1]
    got = _ours(s, w, air, l, HUMMINGBIRD)
    np.testing.assert_allclose(got[:, [1, 3, 5]], 0.0, atol=1e-15)
    assert np.abs(got[:, 4]).min() > 0  # but flapping pitches it (k_flap != 0)


# ----------------------------------------------------------------------------- in flight
def test_zero_coefficients_leave_the_aero_part_off():
    # off, the loop compiles without it: the program of every flight so far
    assert not with_features(Params(), Settings()).aero
    assert with_features(with_values(Params(), {"aero.k_z": 1e-4}), Settings()).aero
    assert features_for_keys(["aero.k_flap"], Settings()).aero
    assert not features_for_keys(["wind.mean.x"], Settings()).aero


def test_a_horizontal_wind_is_inert_under_attitude_only_without_the_aerodynamics():
    # the inertness analysis reads the traced loop (no compilation): with the aerodynamic
    # wrench on, the wind reaches the attitude channels' indices
    wind = ["wind.mean.x", "wind.mean.y"]
    assert inert_keys(wind, [Settings(T=0.1, wind=True)]) == wind
    assert inert_keys(wind + ["aero.k_z"], [Settings(T=0.1, wind=True, aero=True)]) == []


#: attitude-reference flights with the wind and the aerodynamics on, under the smooth
#: surrogate law (tanh for sign: the true law's switching makes the indices only piecewise
#: smooth, so finite differences would not converge); the key: the wind's (no turbulence)
FLIGHT = Settings(T=0.5, x64=True, wind=True, aero=True, smooth=True)
KEY = variant_keys(0, [0])[0]
FLIGHT_AERO = {"aero.k_z": 2.32e-4, "aero.k_d": 1.19e-4, "aero.k_flap": 1e-5, "aero.c_Dz": 1e-2}


@jax.jit
def _flight(e, scale, wind_x):
    """One flight with the coefficients FLIGHT_AERO times scale (1 + e) in a wind wind_x
    [m/s] along world x: its phi and theta ISE and final x [m], and their derivatives along
    e (one compiled program for every flight of these tests)."""

    def run(e):
        coefficients = {k: v * scale * (1 + e) for k, v in FLIGHT_AERO.items()}
        params = with_values(Params(), {**coefficients, "wind.mean.x": wind_x})
        r = rollout(jax.tree.map(jnp.asarray, params), FLIGHT, KEY)
        return r.metrics.phi.ISE, r.metrics.theta.ISE, r.final_state.x

    return jax.jvp(run, (e,), (jnp.ones_like(e),))


def _fly(e=0.0, scale=1.0, wind_x=0.0):
    values, slopes = _flight(*(jnp.float64(v) for v in (e, scale, wind_x)))
    return np.array(values), np.array(slopes)


def test_a_horizontal_wind_moves_the_attitude_channels_only_through_the_coefficients():
    (still, _), (windy, _) = _fly(scale=0.0), _fly(scale=0.0, wind_x=5.0)
    (still_aero, _), (windy_aero, _) = _fly(), _fly(wind_x=5.0)
    # coefficients zero: the wind reaches x, y only (phi, theta ISE the same to the bit)
    np.testing.assert_array_equal(still[:2], windy[:2])
    # with them, the attitude too
    assert np.all(np.abs(windy_aero[:2] - still_aero[:2]) > 1e-3 * still_aero[:2])
    assert windy[2] > still[2] + 0.1  # and the wind does push the vehicle downwind


def test_the_gradient_of_an_index_wrt_the_coefficients_matches_finite_differences():
    h = 1e-4
    _, slope = _fly()
    (down, _), (up, _) = _fly(e=-h), _fly(e=h)
    assert np.all(slope[:2] != 0) and np.all(np.isfinite(slope))
    np.testing.assert_allclose(slope[:2], (up[:2] - down[:2]) / (2 * h), rtol=1e-7)
