"""The closed loop: batch equals loop, the paper's altitude row, failures as data, precision."""

import jax
import numpy as np
import pytest
from trees import assert_trees_equal

from jaxquad.physics.param_keys import with_values
from jaxquad.physics.params import Params
from jaxquad.physics.state import CHANNELS, as_array
from jaxquad.sim.batch import chunk_size, simulate, simulate_batch
from jaxquad.sim.settings import Settings

SHORT = Settings(T=1.0, dt=1e-3, x64=True)


def _flat(result):
    return {k: np.asarray(v) for k, v in result.columns().items()}


def _eight_variants():
    rng = np.random.default_rng(0)
    return {
        "plant.m": rng.uniform(0.4, 0.6, 8),
        "plant.k1": rng.uniform(0.2, 0.5, 8),
        "gains.z.lambda": rng.uniform(20, 80, 8),
        "gains.phi.alpha": rng.uniform(2, 8, 8),
        "model.Izz": rng.uniform(0.008, 0.012, 8),
        "plant.w_max": rng.uniform(400, 900, 8),
    }


def test_vmap_over_8_variants_equals_8_single_calls():
    # Under the discontinuous law, XLA's vector and scalar code contract a*b + c into FMAs
    # differently (sigma differs by 1 ulp at the 2nd sample) and sign(sigma) amplifies that
    # to ~1e-7 within a second: a property of the discrete sliding mode, not of batching.
    # The smooth surrogate law is Lipschitz, so there batch and loop must agree to 1e-12.
    overrides = _eight_variants()
    settings = Settings(T=1.0, dt=1e-3, x64=True, smooth=True)
    batch = _flat(simulate_batch(overrides, settings=settings))
    for i in range(8):
        single = _flat(
            simulate(with_values(Params(), {k: v[i] for k, v in overrides.items()}), settings)
        )
        for key, value in single.items():
            if key.endswith("final_error"):  # r - y ~ 1e-5: compare absolutely [m, rad]
                np.testing.assert_allclose(batch[key][i], value, rtol=0, atol=1e-12, err_msg=key)
            else:
                np.testing.assert_allclose(batch[key][i], value, rtol=1e-12, atol=0, err_msg=key)


@pytest.mark.parametrize("x64", [True, False])
def test_a_variant_gives_bit_identical_results_wherever_it_sits_in_the_batch(x64):
    overrides = _eight_variants()
    settings = Settings(T=1.0, dt=1e-3, x64=x64)  # the true, discontinuous law
    base = simulate_batch(overrides, settings=settings)
    perm = np.array([3, 0, 7, 1, 6, 2, 5, 4])
    permuted = simulate_batch({k: v[perm] for k, v in overrides.items()}, settings=settings)
    assert_trees_equal(permuted, base, rows=perm)


@pytest.mark.parametrize("x64", [True, False])
def test_a_batch_run_in_chunks_equals_the_batch_in_one_call(x64):
    # 40 variants (the eight, five times over, each copy its own noise key) in chunks of 16
    # rows: three calls, the last one padded; a chunk is rounded up to 16 rows per device,
    # so fewer variants than that would run in one call whatever the chunk
    overrides = {k: np.tile(v, 5) for k, v in _eight_variants().items()}
    assert chunk_size(40, 1, 16) == 16
    # the true law: bit for bit; the settings of the test above
    settings = Settings(T=1.0, dt=1e-3, x64=x64)
    whole = simulate_batch(overrides, settings=settings)
    chunked = simulate_batch(overrides, settings=settings, chunk=16)  # 16 + 16 + 8 (padded)
    assert_trees_equal(chunked, whole)


def test_paper_law_altitude_row_of_table_iii():
    # SPEC 9: only the altitude row is reproducible: zero state, paper law, fine step.
    result = simulate(Params(), Settings(law="paper", dt=1e-4, x64=True))
    z = result.metrics.z
    assert not bool(result.diverged)
    assert abs(float(z.ISE) / 0.04 - 1) <= 0.25, float(z.ISE)
    assert abs(float(z.IAE) / 0.17 - 1) <= 0.25, float(z.IAE)


def test_diverging_variant_is_flagged_and_leaves_neighbours_untouched():
    alphas = np.array([5.0, 1e6, 4.0])  # the middle one drives phi past pi/2
    settings = Settings(T=2.0, x64=True)
    batch = simulate_batch({"gains.phi.alpha": alphas}, settings=settings)
    assert list(np.asarray(batch.diverged)) == [False, True, False]
    t_div = float(batch.t_diverged[1])
    assert 0.0 < t_div < 2.0 and int(batch.reason[1]) == 2
    cols = _flat(batch)
    for key, value in cols.items():
        if key != "t_diverged":
            assert np.all(np.isfinite(value.astype(float))), key
    # the same batch with a tame middle variant: the neighbours' numbers are bit-identical
    tame = simulate_batch({"gains.phi.alpha": np.array([5.0, 5.5, 4.0])}, settings=settings)
    assert_trees_equal(jax.tree.map(lambda a: np.asarray(a)[[0, 2]], batch), tame, rows=[0, 2])
    # the failed variant's state is frozen at the first sample outside the bounds
    assert np.pi / 2 <= abs(float(batch.final_state.phi[1])) < 2.0
    shorter = simulate_batch({"gains.phi.alpha": alphas}, settings=Settings(T=1.0, x64=True))
    np.testing.assert_array_equal(as_array(shorter.final_state)[1], as_array(batch.final_state)[1])
    assert float(shorter.t_diverged[1]) == t_div


def test_online_indices_equal_the_same_sums_over_the_recorded_trajectory():
    settings = Settings(T=1.0, dt=1e-3, x64=True, record_every=1)
    result = simulate(Params(), settings)
    traj = result.trajectory
    t = np.asarray(traj.t)
    dt = settings.dt
    for ch in CHANNELS:
        e = np.asarray(getattr(traj.r, ch)) - np.asarray(getattr(traj.s, ch))
        u = np.asarray(getattr(traj.u, ch))
        m = getattr(result.metrics, ch)
        np.testing.assert_allclose(float(m.ISE), np.sum(e**2) * dt, rtol=1e-10)
        np.testing.assert_allclose(float(m.IAE), np.sum(np.abs(e)) * dt, rtol=1e-10)
        np.testing.assert_allclose(float(m.ITSE), np.sum(t * e**2) * dt, rtol=1e-10)
        np.testing.assert_allclose(float(m.ITAE), np.sum(t * np.abs(e)) * dt, rtol=1e-10)
        np.testing.assert_allclose(float(m.MSE), np.sum(e**2) * dt / settings.T, rtol=1e-10)
        np.testing.assert_allclose(float(m.effort), np.sum(u**2) * dt, rtol=1e-10)
        np.testing.assert_allclose(float(m.peak_u), np.max(np.abs(u)), rtol=1e-12)
        np.testing.assert_allclose(
            float(m.chattering), np.sum(np.abs(np.diff(u))) / settings.T, rtol=1e-10
        )
    w = as_array(traj.w)
    np.testing.assert_allclose(float(result.peak_rpm), w.max() * 60 / (2 * np.pi), rtol=1e-12)


def test_decimated_trajectory_samples_every_kth_control_instant():
    full = simulate(Params(), Settings(T=1.0, x64=True, record_every=1)).trajectory
    dec = simulate(Params(), Settings(T=1.0, x64=True, record_every=10)).trajectory
    assert dec.t.shape == (100,)
    np.testing.assert_allclose(as_array(dec.s), as_array(full.s)[::10], rtol=1e-12, atol=1e-15)


def test_substeps_and_motor_lag_run_and_agree_with_no_lag_when_tau_is_tiny():
    s = Settings(T=1.0, dt=5e-4, dt_ctrl=1e-3, x64=True)
    base = simulate(Params(), s)
    lag = simulate(with_values(Params(), {"plant.tau_motor": 1e-9}), s)
    np.testing.assert_allclose(float(lag.metrics.z.ISE), float(base.metrics.z.ISE), rtol=1e-9)
    slow = simulate(with_values(Params(), {"plant.tau_motor": 0.05}), s)
    assert float(slow.metrics.z.ISE) != pytest.approx(float(base.metrics.z.ISE), rel=1e-3)


@pytest.mark.parametrize("law", ["equivalent"])
def test_float32_indices_agree_with_float64(law):
    # Stated tolerance: 5 % on every integral index under the equivalent law at dt = 1e-3
    # (measured: <= 1.6 %, z.ITAE, whose late errors are at float32 round-off level).
    a = simulate(Params(), Settings(law=law, x64=False)).to_dict()["metrics"]
    b = simulate(Params(), Settings(law=law, x64=True)).to_dict()["metrics"]
    for ch in CHANNELS:
        for name in ("ISE", "IAE", "ITSE", "ITAE", "MSE", "effort", "peak_u"):
            assert a[ch][name] == pytest.approx(b[ch][name], rel=5e-2), (ch, name)


def test_simulate_batch_refuses_an_empty_batch_and_a_mismatched_variant_index():
    with pytest.raises(ValueError, match="N >= 1"):
        simulate_batch({"plant.m": np.array([])}, settings=Settings(T=0.01))
    with pytest.raises(ValueError, match="variant_index"):
        simulate_batch(
            {"plant.m": np.array([0.5, 0.6])}, settings=Settings(T=0.01), variant_index=np.arange(3)
        )


def test_nonfinite_variant_keeps_its_last_finite_sums_and_state():
    # float32, alpha = 1e30 on phi: the second plant step overflows to inf/NaN. The variant
    # is data: every value finite, the sums and state those of the last finite sample.
    from jaxquad.sim.failure import label

    settings = Settings(T=0.5)
    alphas = np.array([5.0, 1e30, 4.0])
    batch = simulate_batch({"gains.phi.alpha": alphas}, settings=settings)
    cols = _flat(batch)
    for key, value in cols.items():
        if key != "t_diverged":
            assert np.all(np.isfinite(value.astype(float))), key
    assert int(batch.reason[1]) == 1 and "phi" in label(1, int(batch.nonfinite[1]))
    assert np.all(np.isfinite(as_array(batch.final_state)))
    # independent: the same vehicle flown only up to the last finite sample, no failure
    t_div = float(batch.t_diverged[1])
    short = simulate(
        with_values(Params(), {"gains.phi.alpha": 1e30}),
        Settings(T=(round(t_div / settings.dt) - 1) * settings.dt),
    )
    assert not bool(short.diverged)
    for ch in CHANNELS:
        for name in ("ISE", "IAE", "ITSE", "ITAE", "effort", "peak_u"):
            assert float(getattr(getattr(batch.metrics, ch), name)[1]) == float(
                getattr(getattr(short.metrics, ch), name)
            ), (ch, name)
    np.testing.assert_array_equal(as_array(batch.final_state)[1], as_array(short.final_state))
    tame = _flat(simulate_batch({"gains.phi.alpha": np.array([5.0, 5.5, 4.0])}, settings=settings))
    for key in cols:
        np.testing.assert_array_equal(cols[key][[0, 2]], tame[key][[0, 2]], err_msg=key)
