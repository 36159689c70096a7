"""The controller family (issue 18), each law against something independent: the implicit
law's own defining equations and the L T^2 bound of Seeber & Andritsch, the linear law inside
smc-sat's boundary layer, the PID loop against scipy.signal's step response, the adaptive
gain's boundedness, and the whole loop of smc and st-implicit against the numpy baseline."""

import os
import sys

import jax
import numpy as np
import pytest
import scipy.signal

from jaxquad import Params, Settings, simulate, simulate_batch, with_values
from jaxquad.control.adaptive import AdaptiveState, AdaptiveSuperTwisting
from jaxquad.control.base import Surrogate
from jaxquad.control.implicit import implicit_super_twisting
from jaxquad.control.pid import PIDState, pid_channel
from jaxquad.control.smc import SlidingModeSaturated, SlidingModeSign
from jaxquad.control.super_twisting import super_twisting
from jaxquad.errors import ConfigError
from jaxquad.physics.params import ChannelGains

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(__file__)), "benchmarks"))
import baseline_numpy as bn  # noqa: E402

TRUE_LAW = Surrogate(False, None)


def _zoh_sine(A, w):
    """Interval integral of d(t) = A sin(w t) over [t0, t0 + T] (exact)."""
    return lambda t0, T: A / w * (np.cos(w * t0) - np.cos(w * (t0 + T)))


def _channel_run(law, x0, T, n, disturbance=None):
    """sigma_{k+1} = sigma_k + T v_k + int d over the sample (the exact ZOH channel);
    ``law(sigma, state) -> (v, state)``. Returns sigma_k and v_k, (n,) each."""
    x, state = x0, None
    xs, vs = np.empty(n), np.empty(n)
    for k in range(n):
        v, state = law(x, state)
        v = float(v)
        xs[k], vs[k] = x, v
        x = x + T * v + (disturbance(k * T, T) if disturbance else 0.0)
    return xs, vs


def _jitted(channel_law, g, T):
    """``channel_law(sigma, w, g, T)`` jitted for fixed gains and sample time, as the loop
    runs it: one call per sample instead of dozens of dispatched operations."""
    return jax.jit(lambda x, w: channel_law(x, w, g, T))


def _implicit(g, T):
    step = _jitted(implicit_super_twisting, g, T)

    def law(x, w):
        return step(np.float64(x), np.float64(0.0 if w is None else w))

    return law


# ------------------------------------------------------------------ st-implicit
def test_implicit_law_solves_its_defining_inclusion():
    # z = x + T (v - w+), v = -k1 |z|^(1/2) xi + 2 w+ - w, w+ = w - T k2 xi, xi in Sgn(z)
    rng = np.random.default_rng(0)
    k1, k2, T = 3.0, 4.0, 1e-2
    g = ChannelGains(lam=k1, alpha=k2)
    for x, w in zip(rng.normal(0, 1e-3, 200) * rng.choice([1, 1e3], 200), rng.normal(0, 1, 200)):
        v, w_next = (float(a) for a in implicit_super_twisting(x, w, g, T))
        z = x + T * (v - w_next)
        xi = (w - w_next) / (T * k2)
        if abs(z) > 1e-12:
            assert xi == pytest.approx(np.sign(z), abs=1e-9)
        else:
            assert -1 - 1e-9 <= xi <= 1 + 1e-9
        # (z is recomputed from the outputs: a difference of nearby numbers, whose square
        # root amplifies the round-off when z is small)
        assert v == pytest.approx(-k1 * np.sqrt(abs(z)) * xi + 2 * w_next - w, rel=1e-7, abs=1e-7)


def test_implicit_law_reaches_zero_exactly_and_then_holds_its_input():
    # exact in real arithmetic two samples after entering the sliding case; in float64
    # sigma stays at round-off (1e-16 of the state) and v constant from there on
    T, g = 1e-3, ChannelGains(lam=15.0, alpha=5.0)
    xs, vs = _channel_run(_implicit(g, T), 0.5, T, 3000)
    first = int(np.argmax(np.abs(xs) < 1e-15))
    assert 0 < first < 1000
    assert np.max(np.abs(xs[first:])) < 1e-15 and np.max(np.abs(np.diff(vs[first:]))) < 1e-12
    # the explicit law on the same channel never gets there: it chatters at the sample rate
    explicit = _jitted(super_twisting, g, T)
    xe, ve = _channel_run(
        lambda x, w: explicit(np.float64(x), np.float64(0.0 if w is None else w)), 0.5, T, 3000
    )
    assert np.min(np.abs(xe[first:])) > 1e-9 and np.sum(np.abs(np.diff(ve[first:]))) > 1.0


def test_implicit_law_accuracy_scales_with_the_sample_time_squared():
    A, w = 1.0, 2 * np.pi
    L = A * w
    k2 = 1.5 * L
    g = ChannelGains(lam=1.5 * np.sqrt(k2 + L), alpha=k2)
    peaks = []
    for T in (1e-3, 2e-3, 4e-3):
        n = int(round(4.0 / T))
        xs, _ = _channel_run(_implicit(g, T), 0.2, T, n, _zoh_sine(A, w))
        peak = np.max(np.abs(xs[n // 2 :]))  # steady state: the last two seconds
        assert peak <= L * T * T * (1 + 1e-6)  # the paper's bound |sigma_k| <= L T^2
        peaks.append(peak)
    np.testing.assert_allclose(np.array(peaks[1:]) / np.array(peaks[:-1]), 4.0, rtol=0.02)


def test_conditioned_implicit_law_never_winds_up():
    A, w, T = 1.0, 2 * np.pi, 1e-3
    L = A * w
    g = ChannelGains(lam=1.5 * np.sqrt(1.5 * L + L), alpha=1.5 * L, u_max=1.5)
    ws = []
    step = _jitted(implicit_super_twisting, g, T)

    def law(x, state):
        v, w_next = step(np.float64(x), np.float64(state or 0.0))
        ws.append(float(w_next))
        return v, w_next

    xs, vs = _channel_run(law, 3.0, T, 6000, _zoh_sine(A, w))
    assert np.max(np.abs(vs)) <= 1.5 and np.max(np.abs(ws)) <= 1.5
    assert np.max(np.abs(xs[-2000:])) <= L * T * T * (1 + 1e-6)  # recovered the bound


# ------------------------------------------------------------------ smc, smc-sat
def test_smc_sat_inside_the_layer_is_the_linear_law_and_smc_the_sign_law():
    g = ChannelGains(lam=1.0, alpha=1.0, K=4.0, width=0.2)
    sat, sign = SlidingModeSaturated(), SlidingModeSign()
    for s in np.linspace(-0.19, 0.19, 9):
        v, _ = sat.channel((), np.float64(s), g, 1e-3, TRUE_LAW)
        assert float(v) == pytest.approx(-(4.0 / 0.2) * s, rel=1e-12, abs=1e-15)
    for s in (-3.0, -0.21, 0.21, 3.0):
        assert float(sat.channel((), np.float64(s), g, 1e-3, TRUE_LAW)[0]) == -4.0 * np.sign(s)
        assert float(sign.channel((), np.float64(s), g, 1e-3, TRUE_LAW)[0]) == -4.0 * np.sign(s)


# ------------------------------------------------------------------ pid
def test_pid_altitude_step_matches_scipy_signal_step_response():
    # perfect model, level attitude: the z channel is dde = v, so z follows the continuous
    # PID loop (derivative on the measured rate, first-order filter) to O(dt)
    kp, ki, kd, tau = 300.0, 1000.0, 30.0, 0.002
    settings = Settings(
        controller="pid", reference="step", T=2.0, dt=1e-4, x64=True, record_every=1
    )
    zero_att = {f"ref.{a}": 0.0 for a in ("phi", "theta", "psi")}
    # a 1 cm step: the thrust stays positive (a 1 m step would ask for negative thrust)
    params = with_values(Params(), {**zero_att, "ref.z": 0.01, "plant.k3": 0.0, "model.k3": 0.0})
    traj = simulate(params, settings).trajectory
    num = np.polymul([kp, ki], [tau, 1.0])
    den = [tau, 1.0, kd + kp * tau, kp + ki * tau, ki]
    t = np.asarray(traj.t)
    _, z_ref = scipy.signal.step((num, den), T=t)
    np.testing.assert_allclose(np.asarray(traj.s.z), 0.01 * z_ref, atol=1e-5)
    assert np.max(z_ref) > 1.1  # the comparison covers the overshoot


def test_pid_holds_its_integral_while_clipped_and_driven_further_out():
    g = ChannelGains(lam=1.0, alpha=1.0, kp=10.0, ki=5.0, kd=0.0, tau_d=0.0, u_max=2.0)
    x = PIDState(np.float64(0.0), np.float64(0.0))
    for _ in range(100):  # e = 1: v* = -(10 + 5 I) < -2, clipped; integrating makes it worse
        v, x = pid_channel(x, np.float64(1.0), np.float64(0.0), g, 1e-2)
        assert float(v) == -2.0
    assert float(x.integral) == 0.0
    v, x = pid_channel(x, np.float64(-0.1), np.float64(0.0), g, 1e-2)  # back inside: integrates
    assert float(x.integral) == pytest.approx(-1e-3)


# ------------------------------------------------------------------ st-adaptive
def test_adaptive_gain_stays_bounded_and_stops_growing_once_sliding():
    A, w, T = 1.0, 2 * np.pi, 1e-3
    g = ChannelGains(
        lam=0.5, alpha=0.0, omega=20.0, gamma=2.0, mu=0.01, lam_min=0.1, epsilon=1.0, beta0=2.0
    )
    law = AdaptiveSuperTwisting()
    gains = []
    # jitted as the loop runs it: one call per sample instead of ~30 dispatched operations
    channel = jax.jit(lambda state, sigma: law.channel(state, sigma, g, T, TRUE_LAW))

    def run(x, state):
        state = state or AdaptiveState(np.float64(0.0), np.float64(g.lam))
        v, nxt = channel(state, np.float64(x))
        gains.append(float(nxt.lam))
        return v, nxt

    xs, _ = _channel_run(run, 1.0, T, 20000, _zoh_sine(A, w))
    gains = np.array(gains)
    assert np.all(gains >= 0.1) and np.all(np.isfinite(gains))
    assert gains.max() < 50.0
    # sliding (|sigma| <= a few mu) from the second half on; the gain does not grow there
    assert np.max(np.abs(xs[10000:])) < 10 * g.mu
    assert gains[10000:].max() <= gains[5000:10000].max() + 1e-9


# ------------------------------------------------------------------ whole loop, baselines
@pytest.mark.parametrize("controller", ["smc", "st-implicit"])
def test_whole_loop_matches_the_numpy_baseline(controller):
    rng = np.random.default_rng(3)
    keys = ["m", "k1", "k2", "k3", "k4", "k5", "k6"]
    plant = dict(bn.TABLE_II)
    plant.update({k: bn.TABLE_II[k] * rng.uniform(0.7, 1.3, 4) for k in keys})
    K = {"z": 6.0, "phi": 8.0, "theta": 8.0, "psi": 4.0}
    theirs = bn.simulate(plant, T=1.0, dt=1e-3, law=controller, K=K)
    base = with_values(Params(), {f"gains.{ch}.K": K[ch] for ch in K})
    ov = {f"plant.{k}": np.asarray(plant[k]) for k in keys}
    ours = simulate_batch(ov, base, Settings(controller=controller, T=1.0, x64=True)).columns()
    for ch in bn.CH:
        for name in ("ISE", "IAE", "ITAE", "effort", "peak_u"):
            key = f"{ch}.{name}"
            np.testing.assert_allclose(ours[key], theirs[key], rtol=1e-6, err_msg=key)


# ------------------------------------------------------------------ bad input
def test_unknown_controller_and_foreign_gains_are_one_line_errors():
    with pytest.raises(ConfigError, match="settings.controller: unknown value 'lqr'; allowed: "):
        Settings(controller="lqr")
    from jaxquad.control.registry import check_gain_keys

    with pytest.raises(ConfigError, match="gains.z.lambda: the controller 'pid' has no gain"):
        check_gain_keys(["gains.z.lam"], "pid")
    with pytest.raises(ConfigError, match="settings.stability: condition .* 'smc'"):
        Settings(controller="smc", stability=True)


# ------------------------------------------------------------------ a controller grid axis
def test_a_controller_axis_sweeps_each_law_as_its_own_run(tmp_path):
    from jaxquad.runs.sweep import run_sweep
    from jaxquad.spec.sweep import parse_spec

    raw = {
        "name": "ctl",
        "T": 0.5,
        "x64": True,
        "grid": {
            "settings.controller": ["st-equivalent", "smc-sat", "pid"],
            "plant.m": [0.45, 0.55],
            "gains.z.K": [6.0],
        },
        "report": {"heatmaps": ["z.ITAE"], "axes": ["settings.controller", "plant.m"]},
    }
    spec = parse_spec(raw, str(tmp_path / "ctl.toml"))
    df = run_sweep(spec, out=str(tmp_path / "out"), progress=False)
    assert list(df["settings.controller"]) == ["st-equivalent"] * 2 + ["smc-sat"] * 2 + ["pid"] * 2
    for _, row in df.iterrows():
        values = {"plant.m": row["plant.m"], "gains.z.K": 6.0}
        alone = simulate(
            with_values(Params(), values),
            Settings(controller=row["settings.controller"], T=0.5, x64=True),
        )
        np.testing.assert_allclose(row["z.ITAE"], float(alone.metrics.z.ITAE), rtol=1e-9)
    out = os.listdir(tmp_path / "out")
    assert "heatmap_z_ITAE.png" in out and "failure_map.png" in out
    assert "`st-equivalent`, `smc-sat`, `pid`" in open(tmp_path / "out" / "summary.md").read()


def test_a_gain_no_controller_of_the_axis_reads_is_refused(tmp_path):
    from jaxquad.spec.sweep import parse_spec

    raw = {"grid": {"settings.controller": ["smc", "pid"], "gains.z.lambda": [1.0, 2.0]}}
    with pytest.raises(ConfigError, match=r"\[grid\] gains.z.lambda: the controller 'smc' has no"):
        parse_spec(raw, "s.toml")
    raw = {"grid": {"settings.controller": ["smc", "st-paper"], "gains.z.lambda": [1.0, 2.0]}}
    assert parse_spec(raw, "s.toml").n_variants == 4  # st-paper reads it
    for bad in (["smc", "smc"], [], "smc", [1.0]):
        with pytest.raises(ConfigError, match="settings.controller: an axis of names"):
            parse_spec({"grid": {"settings.controller": bad}}, "s.toml")
    with pytest.raises(ConfigError, match="settings.controller: unknown value 'lqr'"):
        parse_spec({"grid": {"settings.controller": ["smc", "lqr"]}}, "s.toml")


def test_implicit_law_at_1_ms_removes_the_sampling_rate_chattering_of_the_paper_law():
    # issue 18's target, Table I gains, dt_ctrl = 1 ms, float64 (in float32 the deadbeat
    # gain 2/dt amplifies the round-off of sigma: docs/controllers.md)
    runs = {
        c: simulate(Params(), Settings(controller=c, T=4.0, x64=True)).metrics
        for c in ("st-implicit", "st-paper")
    }
    for ch in ("z", "phi", "theta", "psi"):
        imp, paper = getattr(runs["st-implicit"], ch), getattr(runs["st-paper"], ch)
        assert float(imp.chattering) * 10 <= float(paper.chattering), ch
        assert float(imp.ITAE) <= float(paper.ITAE), ch
        assert float(imp.chatter_hz) < 0.05 * 1000.0, ch  # far below the 1 kHz sampling
