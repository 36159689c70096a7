"""jaxquad against two implementations written independently from SPEC 1-9 (benchmarks/)."""

import os
import sys

import numpy as np
import pytest

from jaxquad.physics.param_keys import with_values
from jaxquad.physics.params import Params
from jaxquad.sim.batch import simulate_batch
from jaxquad.sim.settings import Settings

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(__file__)), "benchmarks"))
import baseline_numpy as bn  # noqa: E402

INTEGRALS = ("ISE", "IAE", "ITSE", "ITAE", "MSE", "effort", "peak_u")
KEYS = ["m", "k1", "k2", "k3", "k4", "k5", "k6"]


def _plants(n=6, seed=0):
    rng = np.random.default_rng(seed)
    plant = dict(bn.TABLE_II)
    plant.update({k: bn.TABLE_II[k] * rng.uniform(0.7, 1.3, n) for k in KEYS})
    return plant


def _ours(plant, settings, extra=None):
    ov = {f"plant.{k}": np.asarray(plant[k]) for k in KEYS}
    base = with_values(Params(), extra or {})
    return simulate_batch(ov, base, settings).columns()


def _compare(theirs, ours, names, rtol):
    for ch in bn.CH:
        for name in names:
            key = f"{ch}.{name}"
            np.testing.assert_allclose(ours[key], theirs[key], rtol=rtol, atol=0, err_msg=key)


def test_equivalent_law_matches_numpy_baseline():
    plant = _plants()
    theirs = bn.simulate(plant, T=1.0, dt=1e-3, law="equivalent")
    ours = _ours(plant, Settings(T=1.0, dt=1e-3, x64=True))
    _compare(theirs, ours, INTEGRALS, 1e-6)
    # total variation sums |du| of a signal chattering at 500 Hz: 1e-5
    _compare(theirs, ours, ("chattering",), 1e-5)
    np.testing.assert_allclose(ours["peak_rpm"], theirs["peak_rpm"], rtol=1e-6)


def test_knobs_match_numpy_baseline():
    # model mismatch, rotor limit, U_M, slower controller, motor lag, paper drag form
    plant = _plants(4, seed=1)
    model = dict(bn.TABLE_II, Ixx=0.0055, k3=0.3)
    u_max = {"z": 30.0, "phi": 2.0, "theta": 2.0, "psi": 1.0}
    theirs = bn.simulate(
        plant,
        model=model,
        T=1.0,
        dt=5e-4,
        dt_ctrl=1e-3,
        law="equivalent",
        aero="paper",
        w_max=420.0,
        u_max=u_max,
        tau_motor=0.01,
    )
    extra = {
        "model.Ixx": 0.0055,
        "model.k3": 0.3,
        "plant.w_max": 420.0,
        "plant.tau_motor": 0.01,
        **{f"gains.{ch}.u_max": v for ch, v in u_max.items()},
    }
    ours = _ours(
        plant, Settings(T=1.0, dt=5e-4, dt_ctrl=1e-3, aero_moment="paper", x64=True), extra
    )
    _compare(theirs, ours, INTEGRALS, 1e-6)


def test_paper_law_matches_numpy_baseline_on_a_fine_step():
    plant = _plants(4, seed=2)
    theirs = bn.simulate(plant, T=0.2, dt=1e-5, law="paper")
    ours = _ours(plant, Settings(T=0.2, dt=1e-5, law="paper", x64=True))
    _compare(theirs, ours, INTEGRALS, 1e-6)


def test_both_laws_match_the_numba_loop():
    pytest.importorskip("numba")
    import baseline_numba as bb

    plant = _plants()
    for law, dt, T in (("equivalent", 1e-3, 1.0), ("paper", 1e-5, 0.2)):
        theirs = bb.run(plant, T=T, dt=dt, law=law)
        ours = _ours(plant, Settings(T=T, dt=dt, law=law, x64=True))
        _compare(theirs, ours, ("ISE", "IAE", "ITSE", "ITAE", "effort", "peak_u"), 1e-6)


def test_realism_matches_numpy_baseline():
    """Mean wind and a gust (drag on the airspeed), rotor efficiencies, a payload step and a
    sensor latency, per variant, against the numpy loop written from docs/realism.md."""
    plant = _plants(4, seed=3)
    n = 4
    wind_x = np.array([0.0, 3.0, -2.0, 5.0])
    eta1 = np.array([1.0, 0.9, 0.95, 0.85])
    dm = np.array([0.0, 0.05, -0.05, 0.1])
    gust = (0.3, 0.4, 1.5)  # start, duration, amp on z
    latency = 3
    theirs = bn.simulate(
        plant,
        T=1.0,
        dt=1e-3,
        wind={"mean": (wind_x, 0.0, 0.0), "gust": {"z": gust}},
        eta=[eta1, 1.0, 1.0, 1.0],
        payload={"t": 0.5, "m": dm},
        latency=latency,
    )
    ov = {f"plant.{k}": np.asarray(plant[k]) for k in KEYS}
    ov.update({"wind.mean.x": wind_x, "plant.eta1": eta1, "payload.m": dm})
    base = with_values(
        Params(),
        {
            "wind.gust.z.start": gust[0],
            "wind.gust.z.duration": gust[1],
            "wind.gust.z.amp": gust[2],
            "payload.t": 0.5,
            "sensor.latency": float(latency),
        },
    )
    ours = simulate_batch(ov, base, Settings(T=1.0, dt=1e-3, x64=True)).columns()
    assert len(ours["z.ISE"]) == n
    _compare(theirs, ours, INTEGRALS, 1e-6)
