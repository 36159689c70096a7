"""Wind, sensing, actuation and payload (issue 19) against independent facts: the Dryden
spectra and intensities, exact sample delays, closed-form drift in a steady wind, the
three-rotor forces of a dead rotor, the hover thrust of a heavier vehicle."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import signal

from jaxquad.environment import dryden
from jaxquad.environment.wind_params import Turbulence, Vec3
from jaxquad.errors import ConfigError
from jaxquad.physics import actuation
from jaxquad.physics.actuation_params import RotorFault
from jaxquad.physics.mixer import realised_input
from jaxquad.physics.param_keys import with_values
from jaxquad.physics.params import Params
from jaxquad.physics.state import Rotors, State
from jaxquad.physics.vehicle import Plant
from jaxquad.sensing.realistic import RealisticSensor
from jaxquad.sim.batch import simulate, simulate_batch
from jaxquad.sim.settings import Settings

HOVER = Settings(T=1.0, reference="hover", x64=True)


# ----------------------------------------------------------------------------- turbulence
def _turbulence(altitude, w20, V, h, n_steps, n_var, seed=0):
    """(n_var, n_steps) samples of u, v, w [m/s] from the shaping filters, mean wind V
    along x (so u is x, v is y, w is z)."""
    f = dryden.make_filter(
        Turbulence(w20=w20, altitude=altitude, v_min=1.0), Vec3(V, 0.0, 0.0), jnp.float64(h)
    )
    keys = jax.random.split(jax.random.PRNGKey(seed), n_var)

    def one(key):
        g0 = dryden.stationary_state(f, jax.random.normal(jax.random.fold_in(key, 2**31), (5,)))

        def step(g, k):
            g = dryden.advance(g, f, jax.random.normal(jax.random.fold_in(key, k), (5,)))
            return g, dryden.velocity(g, f)

        return jax.lax.scan(step, g0, jnp.arange(n_steps))[1]

    return [np.asarray(a) for a in jax.jit(jax.vmap(one))(keys)]


def test_turbulence_spectra_and_variances_match_the_dryden_model():
    altitude, w20, V, h = 10.0, 8.0, 10.0, 0.01
    u, v, w = _turbulence(altitude, w20, V, h, n_steps=8192, n_var=256)
    L_u, L_v, L_w, s_u, s_v, s_w = (float(x) for x in dryden.scales(altitude, w20))
    # the low-altitude form, by hand: h = 32.8 ft, L_u = h / (0.177 + 0.000823 h)^1.2
    h_ft = altitude / 0.3048
    assert L_w == pytest.approx(altitude)
    assert L_u == pytest.approx(h_ft / (0.177 + 0.000823 * h_ft) ** 1.2 * 0.3048)
    assert s_w == pytest.approx(0.8) and s_u == pytest.approx(
        0.8 / (0.177 + 0.000823 * h_ft) ** 0.4
    )
    for x, sigma in ((u, s_u), (v, s_v), (w, s_w)):
        assert np.var(x) == pytest.approx(sigma**2, rel=0.06)
    # Welch over every variant, against the spectra over one decade, 0.3 to 3 Hz
    f, p_u = signal.welch(u, fs=1 / h, nperseg=1024, axis=-1)
    _, p_v = signal.welch(v, fs=1 / h, nperseg=1024, axis=-1)
    _, p_w = signal.welch(w, fs=1 / h, nperseg=1024, axis=-1)
    band = (f >= 0.3) & (f <= 3.0)
    omega = 2 * np.pi * f[band]
    # the spectra are one-sided per rad/s; Welch's per Hz: times 2 pi
    expect_u = 2 * np.pi * np.asarray(dryden.psd_longitudinal(omega, s_u, L_u, V))
    expect_v = 2 * np.pi * np.asarray(dryden.psd_transverse(omega, s_v, L_v, V))
    expect_w = 2 * np.pi * np.asarray(dryden.psd_transverse(omega, s_w, L_w, V))
    for got, expect in ((p_u, expect_u), (p_v, expect_v), (p_w, expect_w)):
        ratio = got.mean(axis=0)[band] / expect
        assert np.all(np.abs(ratio - 1) < 0.10), ratio


def test_the_exact_discretisation_holds_for_coarse_and_fine_sample_times():
    # the stationary variance is kept whatever h / tau is (an Euler filter would drift)
    for h in (1e-4, 0.5):
        u, v, w = _turbulence(50.0, 10.0, 5.0, h, n_steps=512, n_var=512, seed=3)
        _, _, _, s_u, s_v, s_w = (float(x) for x in dryden.scales(50.0, 10.0))
        for x, sigma in ((u, s_u), (v, s_v), (w, s_w)):
            # ensemble variance at the last sample: 512 independent draws
            assert np.var(x[:, -1]) == pytest.approx(sigma**2, rel=0.2)


# ----------------------------------------------------------------------------- wind in the loop
def test_still_air_with_the_wind_model_on_equals_the_plain_model():
    params = Params()
    plain = simulate(params, HOVER)
    windy = simulate(params, dataclasses.replace(HOVER, wind=True))
    for a, b in zip(jax.tree.leaves(plain.metrics), jax.tree.leaves(windy.metrics)):
        assert float(a) == pytest.approx(float(b), rel=1e-12, abs=1e-15)
    assert np.allclose(np.asarray(plain.final_state), np.asarray(windy.final_state), 0, 1e-14)


def test_a_steady_wind_drifts_the_level_vehicle_as_the_closed_form():
    # The wind enters only m ddx = ... - k1 (dx - W), which is linear in dx, and nothing the
    # controller sees (z and the angles) depends on x: so the windy run minus the still one
    # is exactly the response of m d/dt D = -k1 (D - W), D = W (1 - exp(-k1 t / m)).
    # HOVER with the wind on: the windy program of the test above flies both runs
    W, T = 3.0, HOVER.T
    s = dataclasses.replace(HOVER, wind=True)
    windy = simulate(with_values(Params(), {"wind.mean.x": W}), s)
    still = simulate(Params(), s)
    for a, b in ((windy.final_state.z, still.final_state.z), (windy.metrics, still.metrics)):
        assert all(np.array_equal(u, v) for u, v in zip(jax.tree.leaves(a), jax.tree.leaves(b)))
    a = Params().plant.k1 / Params().plant.m
    d_dx = float(windy.final_state.dx - still.final_state.dx)
    d_x = float(windy.final_state.x - still.final_state.x)
    assert d_dx == pytest.approx(W * (1 - np.exp(-a * T)), rel=1e-9)
    assert d_x == pytest.approx(W * (T - (1 - np.exp(-a * T)) / a), rel=1e-9)
    assert float(windy.final_state.y - still.final_state.y) == 0.0


def test_a_one_cosine_gust_is_zero_outside_its_window_and_peaks_at_mid_duration():
    from jaxquad.environment.wind import gust
    from jaxquad.environment.wind_params import Gust

    g = Gust(start=1.0, duration=0.4, amp=2.5)
    t = np.array([0.0, 0.99, 1.0, 1.1, 1.2, 1.4, 1.41, 5.0])
    got = np.asarray(gust(g, jnp.asarray(t)))
    expect = np.where((t >= 1.0) & (t <= 1.4), 1.25 * (1 - np.cos(2 * np.pi * (t - 1.0) / 0.4)), 0)
    assert np.allclose(got, expect, atol=1e-12) and got[4] == pytest.approx(2.5)


def test_turbulence_is_reproducible_per_variant_wherever_it_sits_in_the_batch():
    values = np.array([2.0, 4.0, 6.0, 8.0, 3.0])
    s = dataclasses.replace(HOVER, T=0.5, x64=False)
    a = simulate_batch({"wind.turbulence.w20": values}, settings=s, seed=7)
    order = np.array([3, 0, 4, 1, 2])
    b = simulate_batch(
        {"wind.turbulence.w20": values[order]}, settings=s, seed=7, variant_index=order
    )
    for leaf_a, leaf_b in zip(jax.tree.leaves(a.final_state), jax.tree.leaves(b.final_state)):
        assert np.array_equal(np.asarray(leaf_a)[order], np.asarray(leaf_b))
    assert np.unique(np.asarray(a.final_state.x)).size == len(values)


def test_gradients_through_the_wind_match_finite_differences():
    # the smooth surrogate (SPEC 6): the true law's chattering is not differentiable
    s = dataclasses.replace(HOVER, T=0.3, wind=True, smooth=True)
    from jaxquad.sim.closed_loop import rollout

    def f(x):
        p = with_values(Params(), {"wind.mean.z": x, "wind.turbulence.w20": 4.0})
        return rollout(jax.tree.map(jnp.float64, p), s, jax.random.PRNGKey(1)).metrics.z.ISE

    # one compiled program gives the gradient and the two values of the difference quotient
    value_and_grad = jax.jit(jax.value_and_grad(f))
    g = float(value_and_grad(1.0)[1])
    step = 1e-5
    fd = (float(value_and_grad(1.0 + step)[0]) - float(value_and_grad(1.0 - step)[0])) / (2 * step)
    assert np.isfinite(g) and g == pytest.approx(fd, rel=1e-5)


# ----------------------------------------------------------------------------- sensing
def _state(**values) -> State:
    """A float64 state, zero but for ``values``."""
    return State(*([jnp.float64(0.0)] * 12))._replace(
        **{k: jnp.float64(v) for k, v in values.items()}
    )


def _sensor_outputs(latency, period, n_steps=20, k_step=7, buffer=4, common=0.0):
    sensor = RealisticSensor(latency_buffer=buffer, noise=False, differentiator=False, dt_ctrl=1e-3)
    params = with_values(
        Params(),
        {"sensor.phi.latency": latency, "sensor.phi.period": period, "sensor.latency": common},
    )
    params = jax.tree.map(jnp.float64, params)
    state = sensor.init(params, jnp.float64)
    seen = []
    for k in range(n_steps):
        s = _state(phi=1.0 if k >= k_step else 0.0, z=k)
        out, state = sensor.measure(state, s, jnp.int32(k), params, None)
        seen.append((float(out.phi), float(out.z)))
    return np.array(seen)


@pytest.mark.parametrize("buffer", [4, 12])  # both layouts of the delay line
@pytest.mark.parametrize("latency", [0, 1, 3, 4])
def test_a_latency_of_n_samples_delays_the_measured_step_by_exactly_n(latency, buffer):
    out = _sensor_outputs(latency, 1, buffer=buffer)
    assert int(np.argmax(out[:, 0] > 0.5)) == 7 + latency
    assert np.array_equal(out[:, 1], np.arange(20))  # the other channels are not delayed


@pytest.mark.parametrize("buffer", [4, 12])
def test_the_common_latency_adds_to_each_channels_own(buffer):
    out = _sensor_outputs(1, 1, common=2.0, buffer=buffer)
    assert int(np.argmax(out[:, 0] > 0.5)) == 7 + 3
    assert np.array_equal(out[2:, 1], np.arange(18))  # z: the common two samples only


def test_a_slow_sensor_holds_each_reading_for_its_period():
    out = _sensor_outputs(0, 3)
    # readings at k = 0, 3, 6, 9, ...: the step at k = 7 is read at k = 9
    assert int(np.argmax(out[:, 0] > 0.5)) == 9


@pytest.mark.parametrize("buffer", [4, 12])
def test_latency_delays_the_controllers_response_by_exactly_n_samples(buffer):
    """In the closed loop: a payload step at t_p changes the inputs first at the sample the
    controller sees its effect; with latency n that sample is n later (the inputs of the
    runs with and without the payload are identical before, bit for bit)."""
    T = 0.2
    first = {}
    for n in (0, 3):
        s = Settings(T=T, reference="hover", x64=True, record_every=1, latency_buffer=buffer)
        # start in hover at the set-point: no climb whose thrust would clip at zero
        base = {f"sensor.{ch}.latency": float(n) for ch in ("z", "phi", "theta", "psi")}
        base["init.z"] = 1.0
        with_payload = {**base, "payload.m": 0.1, "payload.t": 0.05}
        u_a = simulate(with_values(Params(), base), dataclasses.replace(s, payload=True))
        u_b = simulate(with_values(Params(), with_payload), s)
        d = np.asarray(u_b.trajectory.u.z) - np.asarray(u_a.trajectory.u.z)
        first[n] = int(np.argmax(d != 0))
        assert np.all(d[: first[n]] == 0) and first[n] > 0
    assert first[3] - first[0] == 3


def test_quantisation_and_bias_are_applied_before_the_controller_sees_the_state():
    sensor = RealisticSensor(latency_buffer=0, noise=False, differentiator=False, dt_ctrl=1e-3)
    params = jax.tree.map(
        jnp.float64,
        with_values(
            Params(), {"sensor.z.quant": 0.25, "sensor.z.bias": 0.1, "sensor.z.rate_quant": 0.5}
        ),
    )
    out, _ = sensor.measure(
        sensor.init(params, jnp.float64), _state(z=0.3, dz=0.74), jnp.int32(0), params, None
    )
    assert float(out.z) == 0.5 and float(out.dz) == 0.5


def test_the_differentiator_estimates_the_rate_of_a_ramp():
    # a ramp y = a k dt seen through s / (tau s + 1): the estimate tends to a, as the
    # backward-Euler recursion d_k = (tau d_{k-1} + a dt) / (tau + dt) says, exactly
    dt, tau, a = 1e-3, 0.01, 2.0
    sensor = RealisticSensor(latency_buffer=0, noise=False, differentiator=True, dt_ctrl=dt)
    params = jax.tree.map(jnp.float64, with_values(Params(), {"sensor.theta.tau_diff": tau}))
    state, d = sensor.init(params, jnp.float64), 0.0
    for k in range(200):
        out, state = sensor.measure(
            state,
            _state(theta=a * k * dt, dtheta=99.0),
            jnp.int32(k),
            params,
            None,
        )
        d = 0.0 if k == 0 else (tau * d + a * dt) / (tau + dt)
        assert float(out.dtheta) == pytest.approx(d, rel=1e-12, abs=1e-15)
    assert d == pytest.approx(a, rel=1e-3)


# ----------------------------------------------------------------------------- actuation
def test_a_rotor_at_zero_thrust_leaves_exactly_the_three_rotor_forces_and_torques():
    p = Plant()
    w = Rotors(400.0, 410.0, 420.0, 430.0)
    fault = RotorFault(rotor=2.0, t=0.5, fraction=0.0)
    before = realised_input(w, p, actuation.efficiencies(0.4, p, fault))
    after = realised_input(w, p, actuation.efficiencies(0.5, p, fault))
    F1, F2, F3, F4 = (p.b * wi**2 for wi in w)
    c = p.d / p.b
    assert float(before.u1) == pytest.approx(F1 + F2 + F3 + F4, rel=1e-14)
    # rotor 2 gone: its thrust, its roll lever and its yaw drag vanish
    assert float(after.u1) == pytest.approx(F1 + F3 + F4, rel=1e-14)
    assert float(after.u2) == pytest.approx(p.l * F4, rel=1e-14)
    assert float(after.u3) == pytest.approx(p.l * (F3 - F1), rel=1e-14)
    assert float(after.u4) == pytest.approx(c * (F1 + F3 - F4), rel=1e-14)


def test_efficiencies_scale_each_rotors_thrust():
    p = dataclasses.replace(Plant(), eta1=0.9, eta3=0.5)
    w = Rotors(400.0, 400.0, 400.0, 400.0)
    got = realised_input(w, p, actuation.efficiencies(0.0, p, RotorFault()))
    F = p.b * 400.0**2
    assert float(got.u1) == pytest.approx(F * (0.9 + 1 + 0.5 + 1), rel=1e-14)
    assert float(got.u3) == pytest.approx(p.l * F * (0.5 - 0.9), rel=1e-14)


def test_motors_rise_and_fall_with_their_own_time_constants():
    w = Rotors(100.0, 500.0, 300.0, 300.0)
    cmd = Rotors(300.0, 300.0, 300.0, 400.0)
    dt, rise, fall = 0.01, 0.02, 0.05
    out = actuation.motor_lag(w, cmd, rise, fall, dt)
    assert float(out.w1) == pytest.approx(300 - 200 * np.exp(-dt / rise), rel=1e-14)
    assert float(out.w2) == pytest.approx(300 + 200 * np.exp(-dt / fall), rel=1e-14)
    assert float(out.w3) == 300.0
    same = actuation.motor_lag(w, cmd, rise, -1.0, dt)
    assert float(same.w2) == pytest.approx(300 + 200 * np.exp(-dt / rise), rel=1e-14)


def test_a_payload_step_raises_the_hover_thrust_by_its_weight():
    dm, T, t_p = 0.1, 8.0, 4.0
    s = Settings(T=T, reference="hover", x64=True, record_every=1)
    r = simulate(with_values(Params(), {"payload.m": dm, "payload.t": t_p}), s)
    t, u1 = np.asarray(r.trajectory.t), np.asarray(r.trajectory.u.z)
    before = u1[(t >= t_p - 0.5) & (t < t_p)].mean()
    after = u1[t >= T - 0.5].mean()
    g = Params().plant.g
    assert before == pytest.approx(Params().plant.m * g, rel=1e-4)
    assert after - before == pytest.approx(dm * g, rel=1e-3)


# ----------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "values, key, allowed",
    [
        ({"wind.turbulence.w20": -1.0}, "wind.turbulence.w20", ">= 0"),
        ({"wind.turbulence.altitude": 1000.0}, "wind.turbulence.altitude", "[3.048, 304.8]"),
        ({"sensor.phi.latency": 1000.0}, "sensor.phi.latency", "0 .. 999"),
        ({"sensor.phi.latency": 1.5}, "sensor.phi.latency", "whole number"),
        ({"fault.fraction": 0.5, "fault.t": 2.0}, "fault.t", "[0, T = 1]"),
        ({"fault.rotor": 5.0}, "fault.rotor", "1, 2, 3, 4"),
        ({"plant.eta2": 0.0}, "plant.eta2", "(0, 1]"),
        ({"plant.eta2": 1.2}, "plant.eta2", "(0, 1]"),
        ({"payload.m": 0.1, "payload.t": -1.0}, "payload.t", ">= 0"),
        ({"wind.gust.y.amp": 1.0, "wind.gust.y.start": 3.0}, "wind.gust.y.start", "[0, T = 1]"),
    ],
)
def test_bad_realism_values_are_refused_naming_the_key_and_range(values, key, allowed):
    with pytest.raises(ConfigError) as exc:
        simulate(with_values(Params(), values), Settings(T=1.0))
    assert exc.value.field == key and allowed in str(exc.value)


def test_a_delay_line_longer_than_the_run_is_refused():
    with pytest.raises(ConfigError, match="settings.latency_buffer"):
        Settings(T=0.01, latency_buffer=10)


# ----------------------------------------------------------------------------- studies, CLI
def test_the_shipped_study_turns_on_wind_and_sensing_with_one_delay_line():
    from jaxquad.spec.sweep import load_spec

    spec = load_spec("sweeps/realism_wind.toml")
    s = spec.settings
    assert s.wind and s.sensing and s.noise and s.reference == "hold"
    assert s.latency_buffer == max(spec.grid["sensor.latency"])


def test_each_configuration_flies_its_airframe_reference_and_controller():
    from jaxquad.spec.sweep import parse_spec
    from jaxquad.studies.realism import PAPER_AERO, TUNED, configurations

    runs = {
        c.name: c for c in configurations(tuned_gains="reports/tuning/tune_equivalent/gains.toml")
    }
    aero = parse_spec(runs["paper-aero_helix_pid"].raw, "sweeps/realism_wind.toml")
    assert aero.vehicle == "paper" and aero.settings.reference == "helix"
    assert aero.settings.controller == "pid" and aero.settings.aero
    assert float(aero.base.aero.k_d) == PAPER_AERO["aero.k_d"] == 1.19e-4
    plain = parse_spec(runs["paper_hold_smc"].raw, "sweeps/realism_wind.toml")
    assert not plain.settings.aero and not runs["paper_hold_smc"].labels()["aero"]
    cf = runs["crazyflie_hold_st-implicit"]
    assert cf.labels() == {
        "vehicle": "crazyflie",
        "aero": True,  # the preset's own coefficients
        "reference": "hold",
        "controller": "st-implicit",
        "outer": "pid",  # the default outer loop, written into the configuration
    }
    tuned = runs[f"paper_hold_{TUNED}"]
    assert tuned.raw["controller"] == "st-equivalent" and "gains_file" in tuned.raw
    assert not any(n.startswith(("paper-aero", "crazyflie")) and TUNED in n for n in runs)


def test_the_identity_changes_with_a_preset_value(monkeypatch):
    from jaxquad.physics import presets
    from jaxquad.studies.realism import realism_identity

    before = realism_identity()["spec_sha256"]
    heavier = dataclasses.replace(
        presets.CRAZYFLIE, vehicle={**presets.CRAZYFLIE.vehicle, "m": 0.031}
    )
    monkeypatch.setitem(presets.VEHICLES, "crazyflie", heavier)
    assert realism_identity()["spec_sha256"] != before


def _flights(not_converged, **extra):
    """Flights of one hand-made configuration over two mean winds, one w20, three latencies,
    two plants per cell (``not_converged``: 12 booleans, cells in that order)."""
    import pandas as pd

    cells = [(m, 0.0, lat) for m in (0.0, 9.0) for lat in (0, 4, 8) for _ in range(2)]
    df = pd.DataFrame(cells, columns=["wind.mean.x", "wind.turbulence.w20", "sensor.latency"])
    df["not_converged"] = not_converged
    return df.assign(vehicle="v", aero=False, reference="hold", controller="c", **extra)


def test_the_failure_boundary_is_the_first_latency_with_half_the_plants_not_converged():
    from jaxquad.studies.realism_tables import BOUNDARY, failure_boundary, not_converged

    bad = [False, False, False, True, True, True] + [True, False, True, True, True, True]
    b = failure_boundary(_flights(bad))
    first = dict(zip(b["wind.mean.x"], b[BOUNDARY]))
    assert first == {0.0: 4.0, 9.0: 0.0}
    assert list(b.columns[:6]) == [
        "vehicle",
        "aero",
        "reference",
        "controller",
        "wind.mean.x",
        "wind.turbulence.w20",
    ]
    assert np.isnan(failure_boundary(_flights([False] * 12))[BOUNDARY]).all()
    # not converged: diverged, or a final error past the tolerance
    import pandas as pd

    df = pd.DataFrame({"diverged": [False, True, False], "z.final_error": [0.0, 0.0, 0.2]})
    for ch in ("phi", "theta", "psi"):
        df[f"{ch}.final_error"] = 0.0
    assert list(not_converged(df, 0.05, 0.5)) == [False, True, True]


def test_main_effects_are_the_range_of_the_share_over_each_factor():
    from jaxquad.studies.realism_tables import main_effects

    bad = [False, False, False, True, True, True] + [True, False, True, True, True, True]
    e = main_effects(_flights(bad)).set_index("factor")
    # latency: 1/4, 2/4, 4/4; mean wind: 3/6, 5/6; w20: one value
    assert e.loc["sensor.latency", "effect"] == pytest.approx(0.75)
    assert e.loc["sensor.latency", "highest at"] == 8.0
    assert e.loc["wind.mean.x", "effect"] == pytest.approx(1 / 3)
    assert e.loc["wind.turbulence.w20", "effect"] == 0.0


def test_a_dead_rotor_drives_a_channel_out_of_bounds_and_a_healthy_one_none():
    from jaxquad.studies.realism_faults import rotor_faults

    table, _ = rotor_faults(
        "paper", fractions=(1.0, 0.0), controllers=("st-equivalent",), T=2.0, t_fault=1.0
    )
    healthy, dead = table.iloc[0], table.iloc[1]
    assert healthy["first channel out of bounds"] == "none" and not healthy["diverged"]
    assert dead["first channel out of bounds"] in ("z", "phi", "theta", "psi")
    assert 1.0 <= dead["t out [s]"] <= 2.0 and dead["vehicle"] == "paper"
    # the outcome columns every table carries, consistent with the flight's own verdict
    for _, row in table.iterrows():
        assert row["outcome"] in ("converged", "diverged", "unsettled")  # attitude: never lost
        assert (row["outcome"] == "diverged") == row["diverged"]
        assert row["converged"] == (row["outcome"] == "converged")
        assert row["lost"] is None and np.isnan(row["t_lost"])


def test_bad_realism_values_on_the_command_line_are_one_line_errors(capsys):
    from jaxquad.cli import main

    assert main(["simulate", "--T", "0.5", "--set", "wind.turbulence.w20=-1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "wind.turbulence.w20" in err[0] and ">= 0" in err[0]
    assert (
        main(["simulate", "--T", "0.5", "--set", "fault.fraction=0.5", "--set", "fault.t=9"]) == 2
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "fault.t" in err[0] and "[0, T = 0.5]" in err[0]


# ----------------------------------------------------------------------------- noise source
def test_the_counter_hash_draws_are_standard_normal_and_independent():
    from scipy import stats

    from jaxquad._xla import hash_rng

    keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.PRNGKey(5), i))(
        jnp.arange(512, dtype=jnp.uint32)
    )

    @jax.jit
    def draws(keys):
        def per_sample(k):
            return jnp.stack(
                jax.vmap(lambda key: jnp.stack(hash_rng.normals(key, k, 2, 3, jnp.float32)))(keys)
            )

        return jax.vmap(per_sample)(jnp.arange(64))  # (samples, variants, draws)

    z = np.asarray(draws(keys), float)
    flat = z.ravel()
    assert abs(flat.mean()) < 0.01 and abs(flat.var() - 1) < 0.01  # 98,304 draws
    assert stats.kstest(flat, "norm").pvalue > 1e-3
    # independent across draws of a sample, consecutive samples, and neighbouring variants
    pairs = [
        (z[:, :, 0], z[:, :, 1]),
        (z[:-1, :, 0], z[1:, :, 0]),
        (z[:, :-1, 0], z[:, 1:, 0]),
    ]
    for a, b in pairs:
        assert abs(np.corrcoef(a.ravel(), b.ravel())[0, 1]) < 0.02
    # another stream of the same key and sample is another sequence
    other = np.asarray(
        jax.vmap(lambda key: jnp.stack(hash_rng.normals(key, 0, 1, 3, jnp.float32)))(keys)
    )
    assert abs(np.corrcoef(other[:, 0], z[0, :, 0])[0, 1]) < 0.2


def test_the_wind_in_the_loop_keeps_the_dryden_intensity():
    # the environment as the loop runs it (100 Hz updates, held): the vertical turbulence's
    # variance over many variants and samples is sigma_w^2
    from jaxquad.environment.wind import Wind

    wind = Wind(dt_ctrl=1e-3)
    params = jax.tree.map(
        jnp.float64, with_values(Params(), {"wind.mean.x": 5.0, "wind.turbulence.w20": 10.0})
    )
    keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.PRNGKey(2), i))(
        jnp.arange(256, dtype=jnp.uint32)
    )

    def one(key):
        state = wind.init(params, key, jnp.float64)

        def step(st, k):
            st = wind.update(st, k, k.astype(jnp.float64) * 1e-3, 1e-3, params, key)
            return st, st.velocity[2]

        return jax.lax.scan(step, state, jnp.arange(20_000))[1]

    vz = np.asarray(jax.jit(jax.vmap(one))(keys))
    sigma_w = float(dryden.scales(10.0, 10.0)[5])
    assert np.var(vz) == pytest.approx(sigma_w**2, rel=0.06)
    # held between updates: 10 equal control samples per 100 Hz update (entry k is the wind
    # of sample k + 1; samples 10..19 share one update)
    assert np.all(vz[:, 9:19] == vz[:, 9:10]) and np.all(vz[:, 8] != vz[:, 9])


def test_horizon_checks_take_batched_values_and_name_the_variant():
    base = with_values(Params(), {"fault.t": 5.0})
    with pytest.raises(ConfigError) as exc:
        simulate_batch({"fault.fraction": np.array([1.0, 0.5])}, base, Settings(T=1.0))
    assert exc.value.field == "fault.t" and "(variant 1)" in str(exc.value)
    # a batched payload mass with scalar inertias: active where the mass changes
    base = with_values(Params(), {"payload.t": 2.0})
    with pytest.raises(ConfigError, match="payload.t"):
        simulate_batch({"payload.m": np.array([0.0, 0.1])}, base, Settings(T=1.0))


def test_the_payload_scales_with_the_vehicle():
    from jaxquad.studies.realism_faults import PAYLOAD_ARM, payload_steps

    table, trajs = payload_steps(
        "crazyflie", shares=(0.4,), controllers=("st-equivalent",), t_step=0.5, T=1.0
    )
    # 40 % of the preset's 30 g, where the paper's vehicle takes 0.2 kg
    assert table["dm [kg]"].tolist() == [pytest.approx(0.012)]
    assert table["vehicle"].tolist() == ["crazyflie"] and not table["diverged"].any()
    assert PAYLOAD_ARM * 0.5 == pytest.approx(0.1)  # the paper's 0.1 m below the centre
    assert list(trajs) == [("crazyflie", "st-equivalent", pytest.approx(0.012))]


def _wilson_closed_form(k, n, z=1.959963984540054):
    """The Wilson score interval written out (Wilson 1927), independent of scipy."""
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return centre - half, centre + half


def _cells(failures, n=40, latencies=(0, 5, 10, 20)):
    """One configuration and wind condition: ``failures[i]`` of ``n`` plants not converged
    at latency i."""
    import pandas as pd

    rows = [(lat, p, p < k) for lat, k in zip(latencies, failures, strict=True) for p in range(n)]
    df = pd.DataFrame(rows, columns=["sensor.latency", "sample", "not_converged"])
    return df.assign(
        **{"wind.mean.x": 0.0, "wind.turbulence.w20": 0.0},
        vehicle="v",
        aero=False,
        reference="hold",
        controller="c",
    )


def test_each_cells_wilson_interval_and_the_boundarys_interval_follow_the_closed_form():
    from jaxquad.studies.realism_tables import (
        BOUNDARY,
        INTERVAL_HI,
        INTERVAL_LO,
        cell_table,
        failure_boundary,
    )

    # 14/40 and 26/40 have 50 % inside their intervals; 5/40 and 38/40 do not
    failures = (5, 14, 26, 38)
    cells = cell_table(_cells(failures))
    for (_, row), k in zip(cells.iterrows(), failures):
        lo, hi = _wilson_closed_form(k, 40)
        assert row["plants"] == 40 and row["not converged"] == k
        assert row["wilson lo"] == pytest.approx(lo, abs=1e-12)
        assert row["wilson hi"] == pytest.approx(hi, abs=1e-12)
    inside = [lo <= 0.5 <= hi for lo, hi in (_wilson_closed_form(k, 40) for k in failures)]
    assert inside == [False, True, True, False]
    b = failure_boundary(_cells(failures)).iloc[0]
    assert (b[BOUNDARY], b[INTERVAL_LO], b[INTERVAL_HI], b["plants"]) == (10.0, 5.0, 10.0, 40)
    # a sharp step: no cell's interval holds 50 %, the boundary has no interval
    b = failure_boundary(_cells((0, 0, 40, 40))).iloc[0]
    assert b[BOUNDARY] == 10.0 and np.isnan(b[INTERVAL_LO]) and np.isnan(b[INTERVAL_HI])
    # 4 plants: 2 of 4 at latency 5 and 3 of 4 at 10 both hold 50 %
    b = failure_boundary(_cells((0, 2, 3, 4), n=4)).iloc[0]
    assert (b[BOUNDARY], b[INTERVAL_LO], b[INTERVAL_HI]) == (5.0, 5.0, 10.0)


def test_two_boundaries_differ_only_where_their_ranges_do_not_overlap():
    from jaxquad.studies.realism_tables import (
        BOUNDARY,
        INTERVAL_HI,
        INTERVAL_LO,
        compare_boundaries,
    )

    def row(point, lo=np.nan, hi=np.nan):
        return {BOUNDARY: point, INTERVAL_LO: lo, INTERVAL_HI: hi}

    assert compare_boundaries(row(40.0, 20.0, 40.0), row(5.0, 0.0, 10.0)) == "lower"
    assert compare_boundaries(row(5.0, 0.0, 10.0), row(40.0, 20.0, 40.0)) == "higher"
    assert compare_boundaries(row(40.0, 10.0, 40.0), row(5.0, 0.0, 10.0)) == "not distinguishable"
    assert compare_boundaries(row(20.0), row(10.0)) == "lower"  # sharp steps on the grid
    assert compare_boundaries(row(np.nan), row(np.nan)) == "not distinguishable"
    assert compare_boundaries(row(np.nan, 40.0, 40.0), row(10.0)) == "lower"
