"""X frames as built and translational lift (issue 43, items 3 and 4).

The X mixer against a least-squares allocation from four rotor positions at 45 degrees
(RotorPy's ``rotor_pos``); the aerodynamic wrench of an X frame, translational lift
included, against RotorPy's ``compute_body_wrench`` typed again here in numpy (matrix form,
per rotor: rotorpy/vehicles/multirotor.py, spencerfolk/rotorpy commit 0375b1e59fc6) on
random states with unequal rotor speeds; the "+" path of the paper's vehicle against the
pre-X formulas of SPEC 3 to the bit; and, with no aerodynamics and no rotor limits, the
Crazyflie's X against its "+" equivalent (arm sqrt(2) d): the same thrust and torques."""

import dataclasses
import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxquad.cli import main
from jaxquad.errors import ConfigError
from jaxquad.physics import aerodynamics
from jaxquad.physics.aero_params import Aero, uses_aero
from jaxquad.physics.frame import FRAMES, frame_name, rotor_positions
from jaxquad.physics.mixer import forces_from_inputs, realised_input, rotor_commands
from jaxquad.physics.param_keys import parse_assignments, with_values
from jaxquad.physics.params import Params, validate
from jaxquad.physics.presets import vehicle_params
from jaxquad.physics.state import Channels, Rotors
from jaxquad.sim.batch import variant_keys
from jaxquad.sim.closed_loop import rollout
from jaxquad.sim.settings import Settings

#: RotorPy's rotor_pos / d (crazyflie_params.py, hummingbird_params.py: 0.70710678118, to
#: 11 digits, for 1/sqrt 2; exact here, so that a moment that cancels to 1e-3 of its terms
#: compares to the last digits), and rotor_directions
ROTORPY_LITERAL = 0.70710678118
ROTOR_POS = np.array([[1.0, 1, 0], [1, -1, 0], [-1, -1, 0], [-1, 1, 0]]) / math.sqrt(2)
ROTOR_DIR = np.array([1.0, -1, 1, -1])
#: the "+" of SPEC 3 (u2 = l (F4 - F2), u3 = l (F3 - F1)), positions / l
PLUS_POS = np.array([[1.0, 0, 0], [0, -1, 0], [-1, 0, 0], [0, 1, 0]])
#: RotorPy's Hummingbird (hummingbird_params.py: d, k_eta, k_m, the aerodynamic
#: coefficients, k_h = 3.39e-3), with a flapping coefficient of the order of k_d (RotorPy's
#: is 0) so that every term acts
HB = dict(d=0.17, k_eta=5.57e-6, k_m=1.36e-7, c_Dx=0.5e-2, c_Dy=0.5e-2, c_Dz=1e-2,
          k_d=1.19e-4, k_z=2.32e-4, k_h=3.39e-3, k_flap=1e-4)  # fmt: skip
AERO_KEYS = ("c_Dx", "c_Dy", "c_Dz", "k_d", "k_z", "k_flap", "k_h")


def _hat(s):
    return np.array([[0, -s[2], s[1]], [s[2], 0, -s[0]], [-s[1], s[0], 0]])


def rotorpy_body_wrench(omega, w, va, pos, c):
    """``Multirotor.compute_body_wrench`` with ``aero = True``: body force and moment of
    rotor speeds w (4,) at body rates omega (3,) and body airspeed va (3,), rotors at pos
    (4, 3) [m]; the thrust k_eta w^2 and the yaw moments included."""
    local = va[:, None] + _hat(omega) @ pos.T  # (3, 4)
    T = np.array([0, 0, c["k_eta"]])[:, None] * w**2
    D = -np.linalg.norm(va) * np.diag([c["c_Dx"], c["c_Dy"], c["c_Dz"]]) @ va
    H = -w * (np.diag([c["k_d"], c["k_d"], c["k_z"]]) @ local)
    M_flap = np.stack([-c["k_flap"] * w[i] * _hat(local[:, i]) @ [0, 0, 1.0] for i in range(4)], 1)
    T = T + np.array([0, 0, c["k_h"]])[:, None] * (local[0] ** 2 + local[1] ** 2)
    M_force = sum(np.cross(pos[i], (T + H)[:, i]) for i in range(4))
    M_yaw = ROTOR_DIR * (np.array([0, 0, c["k_m"]])[:, None] * w**2)
    return (T + H).sum(axis=1) + D, M_force + (M_yaw + M_flap).sum(axis=1)


def _plant(frame: str, arm: float):
    """The Hummingbird's rotors (b, d) at ``arm`` in layout ``frame``, model = plant."""
    p = vehicle_params("hummingbird").plant
    return dataclasses.replace(p, l=arm, frame=FRAMES[frame])


def _jaxquad_body_wrench(omega, w, va, frame, arm, c):
    """The same from jaxquad's parts: the rotors' input (u1 along body z, u2..u4) and the
    aerodynamic wrench of :mod:`jaxquad.physics.aerodynamics`."""
    u = realised_input(Rotors(*w), _plant(frame, arm))
    hm = aerodynamics.hub_moments(Rotors(*w), FRAMES[frame], arm)
    a = Aero(**{k: c[k] for k in AERO_KEYS})
    force, moment = aerodynamics.body_wrench(tuple(va), tuple(omega), hm, a)
    return jnp.array([force[0], force[1], force[2] + u.u1]), jnp.array(
        [moment[0] + u.u2, moment[1] + u.u3, moment[2] + u.u4]
    )


WRENCH = jax.jit(jax.vmap(_jaxquad_body_wrench, in_axes=(0, 0, 0, None, None, None)),
                 static_argnums=(3,))  # fmt: skip


def _random(n, seed):
    rng = np.random.default_rng(seed)
    # airspeeds to 10 m/s, rates to 3 rad/s, unequal rotor speeds 200..1500 rad/s
    return rng.uniform(-3, 3, (n, 3)), rng.uniform(200, 1500, (n, 4)), rng.uniform(-10, 10, (n, 3))


# ----------------------------------------------------------------------------- geometry, mixer
def test_the_x_rotors_sit_where_rotorpy_puts_them_and_the_plus_on_the_axes():
    d = 0.043
    x = np.array([[float(v) for v in hub] for hub in rotor_positions(FRAMES["x"], d)])
    np.testing.assert_allclose(x, d * ROTOR_POS[:, :2], rtol=1e-15)
    np.testing.assert_allclose(np.abs(x), d * ROTORPY_LITERAL, rtol=1e-11)
    plus = np.array([[float(v) for v in hub] for hub in rotor_positions(FRAMES["+"], d)])
    np.testing.assert_array_equal(plus, d * PLUS_POS[:, :2])
    # every hub at the arm from the centre, on both layouts
    np.testing.assert_allclose(np.hypot(*x.T), d, rtol=1e-15)


def _allocation(pos, c):
    """RotorPy's f_to_TM: rows thrust, (r_i x e3)_x = y_i, (r_i x e3)_y = -x_i, c dir_i."""
    cross = np.cross(pos, [0.0, 0.0, 1.0])
    return np.vstack([np.ones(4), cross[:, 0], cross[:, 1], c * ROTOR_DIR])


def test_the_x_mixer_is_the_least_squares_allocation_of_rotors_at_45_degrees():
    model = vehicle_params("crazyflie").model
    assert frame_name(model.frame) == "x"
    d, c = float(model.l), float(model.d / model.b)
    A = _allocation(d * ROTOR_POS, c)
    rng = np.random.default_rng(0)
    for u in rng.normal(size=(8, 4)) * np.array([0.3, 1e-3, 1e-3, 1e-4]):
        F = np.array([float(f) for f in forces_from_inputs(Channels(*u), model)])
        np.testing.assert_allclose(F, np.linalg.lstsq(A, u, rcond=None)[0], rtol=1e-9, atol=0)
        np.testing.assert_allclose(F, np.linalg.pinv(A) @ u, rtol=1e-9, atol=0)
    # a pure roll or pitch torque tau moves all four rotors by tau / (2 sqrt(2) d)
    for axis in (1, 2):
        tau = 1e-4
        u = Channels(*(tau * np.eye(4)[axis]))
        F = np.array([float(f) for f in forces_from_inputs(u, model)])
        np.testing.assert_allclose(np.abs(F), tau / (2 * math.sqrt(2) * d), rtol=1e-12)


def test_the_x_forward_map_is_rotorpys_allocation_and_inverts_the_mixer():
    plant = vehicle_params("hummingbird").plant
    d, c = float(plant.l), float(plant.d / plant.b)
    A = _allocation(d * ROTOR_POS, c)
    w = np.array([500.0, 620.0, 410.0, 700.0])
    got = realised_input(Rotors(*w), plant)
    F = float(plant.b) * w**2
    np.testing.assert_allclose([got.u1, got.u2, got.u3, got.u4], A @ F, rtol=1e-10)
    assert float(got.Wr) == w[0] - w[1] + w[2] - w[3]
    # round trip: commands from the X mixer realise what was asked
    u = Channels(5.2, 0.03, -0.02, 0.004)
    back = realised_input(rotor_commands(u, vehicle_params("hummingbird").model, np.inf), plant)
    np.testing.assert_allclose([back.u1, back.u2, back.u3, back.u4], list(u), rtol=1e-10)


# ----------------------------------------------------------------------------- aerodynamics
@pytest.mark.parametrize("frame, pos", [("x", ROTOR_POS), ("+", PLUS_POS)])
def test_the_wrench_matches_rotorpys_on_random_states_with_translational_lift(frame, pos):
    omega, w, va = _random(64, seed=1 if frame == "x" else 2)
    d = HB["d"]
    force, moment = WRENCH(omega, w, va, frame, d, HB)
    for i in range(len(w)):
        F, M = rotorpy_body_wrench(omega[i], w[i], va[i], d * pos, HB)
        np.testing.assert_allclose(np.asarray(force[i]), F, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(np.asarray(moment[i]), M, rtol=1e-10, atol=1e-12)
    # each coefficient alone (the rotors' thrust and yaw too, in both)
    for name in AERO_KEYS:
        only = {**HB, **{k: 0.0 for k in AERO_KEYS if k != name}}
        force, moment = WRENCH(omega[:8], w[:8], va[:8], frame, d, only)
        for i in range(8):
            F, M = rotorpy_body_wrench(omega[i], w[i], va[i], d * pos, only)
            np.testing.assert_allclose(np.asarray(force[i]), F, rtol=1e-10, atol=1e-12)
            np.testing.assert_allclose(np.asarray(moment[i]), M, rtol=1e-10, atol=1e-12)


def test_the_x_frames_aerodynamic_moments_differ_from_its_plus_equivalent():
    """The "+" of arm sqrt(2) d (the presets before the X frame) has twice the X frame's
    rate damping k_z l^2 and another moment of unequal rotors: RotorPy's X is not it."""
    omega, w, va = _random(16, seed=3)
    d, only_kz = HB["d"], {**HB, **{k: 0.0 for k in AERO_KEYS if k != "k_z"}}
    # pure roll rate, equal rotors, no airspeed: the damping alone
    p = np.array([[1.0, 0.0, 0.0]])
    w_eq, still = np.full((1, 4), 600.0), np.zeros((1, 3))
    _, mx = WRENCH(p, w_eq, still, "x", d, only_kz)
    _, mp = WRENCH(p, w_eq, still, "+", math.sqrt(2) * d, only_kz)
    assert float(mp[0, 0]) == pytest.approx(2 * float(mx[0, 0]), rel=1e-12)
    assert float(mx[0, 0]) == pytest.approx(-only_kz["k_z"] * 2400.0 * d**2 / 2, rel=1e-12)
    # on random states the X is RotorPy's, the "+" equivalent is not
    _, m_x = WRENCH(omega, w, va, "x", d, HB)
    _, m_p = WRENCH(omega, w, va, "+", math.sqrt(2) * d, HB)
    ref = np.array([rotorpy_body_wrench(*x, d * ROTOR_POS, HB)[1] for x in zip(omega, w, va)])
    np.testing.assert_allclose(np.asarray(m_x), ref, rtol=1e-10, atol=1e-12)
    assert np.abs(np.asarray(m_p) - ref).max() > 1e-3 * np.abs(ref).max()


def test_translational_lift_in_a_forward_airspeed_is_four_k_h_v_squared():
    """Level, not rotating, airspeed (v, 0, 0): each hub sees v, so the lift is 4 k_h v^2
    and makes no moment (RotorPy's form: whatever the rotor speeds)."""
    only = {**{k: 0.0 for k in AERO_KEYS}, "k_h": HB["k_h"]}
    a = Aero(**only)
    weight = 0.5 * 9.81
    for v, share in ((3.0, 0.025), (10.0, 0.28), (15.0, 0.62)):
        for frame in ("x", "+"):
            hm = aerodynamics.hub_moments(Rotors(300.0, 500.0, 0.0, 900.0), FRAMES[frame], HB["d"])
            force, moment = aerodynamics.body_wrench((v, 0.0, 0.0), (0.0, 0.0, 0.0), hm, a)
            assert float(force[2]) == pytest.approx(4 * HB["k_h"] * v**2, rel=1e-14)
            assert [float(m) for m in moment] == [0.0, 0.0, 0.0]
            assert float(force[2]) / weight == pytest.approx(share, abs=0.005)  # issue 43


# ----------------------------------------------------------------------------- "+" unchanged
def _plus_mixer(u, v):
    """SPEC 3's "+" inverse, as written before the X frame (docs/model.md section 3)."""
    roll, pitch, yaw = u.phi * (1.0 / v.l), u.theta * (1.0 / v.l), u.psi * (v.b / v.d)
    odd, even = 0.5 * (u.z + yaw), 0.5 * (u.z - yaw)
    return (0.5 * (odd - pitch), 0.5 * (even - roll), 0.5 * (odd + pitch), 0.5 * (even + roll))


def _plus_rotor_commands(u, model, w_max):
    from jaxquad.physics.mixer import _safe_sqrt

    inv_b = 1.0 / model.b
    forces = _plus_mixer(u, model)
    return Rotors(*(jnp.minimum(_safe_sqrt(jnp.maximum(f, 0.0) * inv_b), w_max) for f in forces))


def _plus_realised(w, p, efficiency=None):
    f1, f2, f3, f4 = (p.b * wi * wi for wi in w)
    if efficiency is not None:
        f1, f2, f3, f4 = (f * e for f, e in zip((f1, f2, f3, f4), efficiency))
    from jaxquad.physics.state import Input

    return Input(f1 + f2 + f3 + f4, p.l * (f4 - f2), p.l * (f3 - f1),
                 (p.d / p.b) * (f1 - f2 + f3 - f4), w.w1 - w.w2 + w.w3 - w.w4)  # fmt: skip


def _fly(params, settings, n):
    """n variants of ``params`` (leaves scalar or (n,)) in one freshly traced program."""
    key = variant_keys(0, [0])[0]
    run = jax.jit(jax.vmap(lambda p: rollout(p, settings, key)))
    return run(jax.tree.map(lambda v: jnp.asarray(np.broadcast_to(v, (n,))), params))


def test_the_paper_vehicle_flies_the_plus_of_spec_3_to_the_bit(monkeypatch):
    import jaxquad.sim.stages as stages

    # no trajectory kept (a smaller program to compile twice): every index sums over the
    # whole flight, so equal indices to the bit are an equal flight
    settings = Settings(T=0.3, x64=True)
    # three plants, two with a rotor limit that clips (the mixer's every branch)
    batch = with_values(Params(), {"plant.m": np.array([0.5, 0.55, 0.45]),
                                   "plant.w_max": np.array([np.inf, 400.0, 300.0])})  # fmt: skip
    ours = _fly(batch, settings, 3)
    monkeypatch.setattr(stages, "rotor_commands", _plus_rotor_commands)
    monkeypatch.setattr(stages, "realised_input", _plus_realised)
    before = _fly(batch, settings, 3)
    for a, b in zip(jax.tree.leaves(ours), jax.tree.leaves(before)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


# ----------------------------------------------------------------------------- X against "+"
def _without_aero_and_limits(frame: str):
    """The Crazyflie without its aerodynamics, rotor limit and motor lag, in layout
    ``frame``: its own X, or the "+" of arm sqrt(2) d (plant and model alike)."""
    p = vehicle_params("crazyflie")
    off = {"aero.k_d": 0.0, "aero.k_z": 0.0, "plant.w_max": np.inf, "plant.tau_motor": 0.0}
    p = with_values(p, off)
    if frame == "+":
        arm = math.sqrt(2) * float(p.plant.l)
        p = with_values(p, {f"{g}.{k}": v for g in ("plant", "model")
                            for k, v in (("frame", 0.0), ("l", arm))})  # fmt: skip
    return p


def test_with_no_aero_and_no_limits_the_x_and_its_plus_equivalent_fly_the_same_input():
    x, plus = _without_aero_and_limits("x"), _without_aero_and_limits("+")
    assert (float(x.plant.frame), float(plus.plant.frame)) == (1.0, 0.0)
    rng = np.random.default_rng(4)
    for u in rng.normal(size=(8, 4)) * np.array([0.1, 2e-4, 2e-4, 2e-5]) + [0.3, 0, 0, 0]:
        ux = realised_input(rotor_commands(Channels(*u), x.model, np.inf), x.plant)
        up = realised_input(rotor_commands(Channels(*u), plus.model, np.inf), plus.plant)
        np.testing.assert_allclose(list(ux)[:4], list(up)[:4], rtol=1e-10, atol=1e-17)
        np.testing.assert_allclose(list(ux)[:4], u, rtol=1e-10, atol=1e-17)
    # in flight (a continuous law: a switching one would turn the rounding of the two
    # mixers into different switching times)
    settings = Settings(T=0.5, record_every=1, x64=True, controller="pid")
    both = jax.tree.map(lambda a, b: np.stack(np.broadcast_arrays(a, b)), x, plus)
    traj = _fly(both, settings, 2).trajectory  # one program: variant 0 the X, 1 the "+"
    for ch in ("z", "phi", "theta", "psi"):
        a, b = np.asarray(getattr(traj.u, ch))
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12 * np.abs(b).max(), err_msg=ch)
    for ch in ("z", "phi", "theta", "psi"):
        a, b = np.asarray(getattr(traj.s, ch))
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12, err_msg=ch)
    assert np.ptp(np.asarray(traj.u.phi)[0]) > 0  # the flight does roll
    # the rotors are not the same: the X spreads roll and pitch over all four
    assert np.abs(np.diff(np.asarray(traj.w.w1), axis=0)).max() > 0


# ----------------------------------------------------------------------------- keys and presets
def test_the_frame_key_takes_names_and_refuses_anything_else():
    assert parse_assignments(["plant.frame=x", "model.frame=+"]) == {
        "plant.frame": 1.0,
        "model.frame": 0.0,
    }
    assert parse_assignments(["plant.frame=1"]) == {"plant.frame": 1.0}
    with pytest.raises(ConfigError, match=r"plant\.frame.*unknown frame 'y'.*\"\+\"") as exc:
        parse_assignments(["plant.frame=y"])
    assert exc.value.field == "plant.frame"
    with pytest.raises(ConfigError, match=r"plant\.frame.*0\.5.*one of 0"):
        validate(with_values(Params(), {"plant.frame": 0.5}))
    with pytest.raises(ConfigError, match=r"aero\.k_h.*-0\.001.*>= 0"):
        validate(with_values(Params(), {"aero.k_h": -1e-3}))


def test_a_spec_takes_the_frame_by_name_on_the_grid_and_fixed_not_monte_carlo():
    from jaxquad.spec.sweep import parse_spec

    spec = parse_spec({"fixed": {"model.frame": "x"}, "grid": {"plant.frame": ["+", "x"]}})
    assert float(spec.base.model.frame) == 1.0
    assert list(spec.grid["plant.frame"]) == [0.0, 1.0]
    with pytest.raises(ConfigError, match=r"\[grid\] plant\.frame.*unknown frame 'o'"):
        parse_spec({"grid": {"plant.frame": ["+", "o"]}})
    mc = {"samples": 2, "fields": {"plant.frame": {"dist": "uniform", "low": 0, "high": 1}}}
    with pytest.raises(ConfigError, match="whole numbers only"):
        parse_spec({"montecarlo": mc})


def test_the_presets_fly_their_frames_and_the_hummingbird_its_translational_lift(capsys):
    assert main(["vehicles", "--json"]) == 0
    out = {o["name"]: o for o in json.loads(capsys.readouterr().out)}
    assert {n: o["frame"] for n, o in out.items()} == {
        "paper": "+",
        "crazyflie": "x",
        "hummingbird": "x",
    }
    for name, d in (("crazyflie", 0.043), ("hummingbird", 0.17)):  # RotorPy's d
        assert out[name]["arm"] == out[name]["plant"]["l"] == out[name]["model"]["l"] == d
        assert out[name]["plant"]["frame"] == out[name]["model"]["frame"] == 1.0
    # RotorPy's hummingbird_params.py: k_h = 3.39e-3; crazyflie_params.py: k_h = 0
    assert out["hummingbird"]["aero"]["k_h"] == 3.39e-3
    assert out["crazyflie"]["aero"]["k_h"] == 0.0 == out["paper"]["aero"]["k_h"]
    assert uses_aero(with_values(Params(), {"aero.k_h": 1e-3}))
    assert main(["keys", "aero", "--csv"]) == 0
    assert "aero.k_h,0.0,N s^2/m^2,>= 0," in capsys.readouterr().out
    assert main(["keys", "plant.frame", "--vehicle", "crazyflie", "--csv"]) == 0
    assert 'plant.frame,1.0,-,"one of 0 (""+""), 1 (""x"")",' in capsys.readouterr().out
