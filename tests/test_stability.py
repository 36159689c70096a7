"""Condition (3.4) a posteriori: known facts of the exact-model loop, closed-form checks."""

import numpy as np
import pytest

from jaxquad.physics.param_keys import with_values
from jaxquad.physics.params import Params
from jaxquad.sim.batch import simulate
from jaxquad.sim.settings import Settings
from jaxquad.stability.a_posteriori import condition

S = Settings(T=2.0, dt=1e-3, x64=True, stability=True)


def test_exact_model_equivalent_run_leaves_only_the_gyroscopic_lag():
    r = simulate(Params(), S)
    cols = r.stability_columns(Params().gains)
    # z and psi: h_eff = h_plant - h_model = 0 (no Wr term), k_eff = 1
    for ch in ("z", "psi"):
        assert cols[f"{ch}.C"] < 1e-9 and cols[f"{ch}.K_m"] == pytest.approx(1.0, abs=1e-12)
        assert cols[f"{ch}.K_M"] == pytest.approx(1.0, abs=1e-12)
    # phi, theta keep Jr (Wr - Wr_prev) terms: non-zero, and zero without rotor inertia
    assert cols["phi.C"] > 1e-3 and cols["theta.C"] > 1e-3
    no_jr = with_values(Params(), {"plant.Jr": 0.0, "model.Jr": 0.0})
    cols0 = simulate(no_jr, S).stability_columns(no_jr.gains)
    assert cols0["phi.C"] < 1e-9 and cols0["theta.C"] < 1e-9


def test_model_mismatch_shows_up_in_k_eff_and_C():
    p = with_values(Params(), {"plant.m": 0.6})
    cols = simulate(p, S).stability_columns(p.gains)
    assert cols["z.K_m"] == pytest.approx(0.5 / 0.6, rel=1e-9)  # gu_plant / gu_model
    assert cols["z.C"] > 1.0


def test_total_derivative_matches_differences_of_the_sampled_h_on_a_smooth_run():
    # a-posteriori max|dh| from AD along the flow against max |Delta h / dt| of recorded h
    import jax.numpy as jnp

    from jaxquad.stability.a_posteriori import loop_terms

    p = with_values(Params(), {"plant.m": 0.55, "gains.z.lambda": 3.0, "gains.z.alpha": 2.0})
    s = Settings(T=1.0, dt=1e-4, x64=True, stability=True, smooth=True, record_every=1)
    r = simulate(p, s)
    tr = r.trajectory
    import jax

    from jaxquad.physics.state import State

    states = State(*(jnp.asarray(np.asarray(v)) for v in tr.s))  # every recorded sample
    h, _ = jax.jit(
        jax.vmap(lambda t, st: loop_terms("equivalent", t, st, 0.0, 0.0, p, "attitude", "signed"))
    )(jnp.asarray(np.asarray(tr.t)), states)
    fd = np.abs(np.diff(np.asarray(h.z))) / s.dt
    assert float(r.stability.z.max_dh) == pytest.approx(fd.max(), rel=2e-2)


def test_condition_closed_form():
    out = condition(
        max_dh=1.0,
        max_dk=0.0,
        max_h_over_k=0.1,
        K_m=2.0,
        K_M=3.0,
        lam=10.0,
        alpha=1.0,
        u_max=np.inf,
        q=0.5,
    )
    lam_min = np.sqrt(2 / (2.0 - 1.0)) * 3.0 * 3.0 * 1.5 / (4.0 * 0.5)
    assert out["lambda_min"] == pytest.approx(lam_min)
    assert out["U_M"] == pytest.approx(0.2) and out["C"] == pytest.approx(1.0)
    assert bool(out["holds"]) == (10.0 > lam_min)
    assert not condition(1.0, 0.0, 0.1, 2.0, 3.0, 10.0, 0.4, np.inf)["holds"]  # K_m alpha < C
    assert condition(1.0, 0.0, 0.6, 2.0, 3.0, 1e6, 5.0, 1.0)["holds"]  # q = 0.6
    assert not condition(1.0, 0.0, 1.2, 2.0, 3.0, 1e6, 5.0, 1.0)["holds"]  # q = 1.2 >= 1


def test_a_sinusoidal_force_enters_C_with_its_closed_form_derivative():
    # exact model, equivalent law: h_eff of z is only the disturbance, -fz(t)/m, so
    # max|dh| = amp * 2 pi f / m
    amp, f = 0.2, 1.5
    p = with_values(Params(), {"disturbance.fz.amp": amp, "disturbance.fz.freq": f})
    cols = simulate(p, S).stability_columns(p.gains)
    assert cols["z.C"] == pytest.approx(amp * 2 * np.pi * f / 0.5, rel=1e-3)
