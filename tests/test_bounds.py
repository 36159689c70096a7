"""A-priori bounds of (3.4) against the known facts of SPEC 10 and recomputation by hand."""

import numpy as np
import pytest

from jaxquad.physics.param_keys import with_values
from jaxquad.physics.params import Params
from jaxquad.stability.a_priori import Box, a_priori


def test_table_i_attitude_and_yaw_gains_satisfy_the_condition_altitude_does_not():
    out = a_priori(Params(), "paper", "attitude", Box(angle=0.25, rate=1.0, dz=2.0), q=0.5)
    for ch in ("phi", "theta", "psi"):
        assert bool(out[ch]["holds"]), ch
    assert not bool(out["z"]["holds"])
    for u_max in (0.01, 0.5, 5.0, 22.0, 100.0, 1e4):  # "for any U_M"
        p = with_values(Params(), {"gains.z.u_max": u_max})
        assert not bool(a_priori(p, "paper")["z"]["holds"]), u_max


def test_altitude_needs_alpha_above_c_minus_k3_over_m_times_g_over_k_m():
    p = Params().plant
    necessary = (3.0 - p.k3 / p.m) * p.g / (np.cos(0.25) ** 2 / p.m)
    assert 11.0 < necessary < 12.5
    for alpha in (1.0, 5.0, 11.0):
        for u_max in (0.01, 1.0, 30.0, 1e3):
            q = with_values(
                Params(), {"gains.z.alpha": alpha, "gains.z.u_max": u_max, "gains.z.lam": 1e6}
            )
            assert not bool(a_priori(q, "paper")["z"]["holds"]), (alpha, u_max)
    # and C never drops below (c - k3/m) g, whatever U_M
    for u_max in (1e-6, 1.0, 10.0):
        C = float(a_priori(with_values(Params(), {"gains.z.u_max": u_max}), "paper")["z"]["C"])
        assert C >= (3.0 - p.k3 / p.m) * p.g


def test_phi_bound_recomputed_by_hand():
    p = Params().plant
    box = Box()
    out = a_priori(Params(), "paper", "attitude", box, q=0.5)["phi"]
    D = p.Jr / p.Ixx * box.Wr + abs((p.Izz - p.Iyy) / p.Ixx) + p.k4 / p.Ixx
    H = 3.0 * (0.174 + 1.0) + 0.174 + D
    U = H * p.Ixx / 0.5
    A = U / p.Ixx + D  # phi and theta alike (Ixx = Iyy)
    D_psi = abs((p.Iyy - p.Ixx) / p.Izz) + p.k6 / p.Izz
    H_psi = 3.0 * 1.174 + 0.174 + D_psi
    A_psi = H_psi * p.Izz / 0.5 / p.Izz + D_psi
    dD = p.Jr / p.Ixx * box.Wr * A + 1.0 * (A + A_psi) + 2 * p.k4 / p.Ixx * A
    C = 3.0 * (0.174 + A) + 0.174 + dD
    assert float(out["U_M"]) == pytest.approx(U)
    assert float(out["C"]) == pytest.approx(C)


def test_exact_model_equivalent_bounds_leave_z_and_psi_free():
    out = a_priori(Params(), "equivalent")
    assert float(out["z"]["C"]) == 0.0 and float(out["psi"]["C"]) == 0.0
    assert float(out["phi"]["C"]) > 0  # the gyroscopic Wr lag
    mism = a_priori(with_values(Params(), {"plant.m": np.array([0.5, 0.6])}), "equivalent")["z"]
    assert float(mism["C"][0]) == 0.0 and float(mism["C"][1]) > 0
    assert float(mism["K_m"][1]) == pytest.approx(0.5 / 0.6)


def test_every_variant_certified_by_any_criterion_converges_in_simulation():
    # property: a sufficient condition is never contradicted (paper law, saturation logic
    # at the certificate's U_M, a step fine enough for the continuous-time statements)
    from jaxquad.reports.stability import gain_grid
    from jaxquad.sim.settings import Settings

    df = gain_grid(
        "psi", np.logspace(-2, 2, 6), np.logspace(-1, 3, 6), Settings(law="paper", T=1.0, dt=1e-5)
    )
    for cert in ("psi.a_priori", "psi.a_posteriori", "psi.lyapunov", "psi.worst_case"):
        certified = df[cert].to_numpy(bool)
        assert certified.any(), cert
        assert df.loc[certified, "psi.converged"].all(), df.loc[certified & ~df["psi.converged"]]


@pytest.mark.parametrize("law", ["paper", "equivalent"])
def test_bounds_over_a_parameter_range_dominate_every_sampled_plant(law):
    from jaxquad.stability.a_priori import RANGE_KEYS, a_priori_range

    box = Box(param_spread=0.3)
    whole = a_priori_range(Params(), law, box=box)
    rng = np.random.default_rng(1)
    nominal = Params().plant
    factors = rng.uniform(0.7, 1.3, (64, len(RANGE_KEYS)))
    sampled = a_priori(
        with_values(
            Params(),
            {f"plant.{k}": getattr(nominal, k) * factors[:, i] for i, k in enumerate(RANGE_KEYS)},
        ),
        law,
        box=box,
    )
    for ch in ("z", "phi", "theta", "psi"):
        assert np.all(sampled[ch]["C"] <= whole[ch]["C"] * (1 + 1e-12)), ch
        assert np.all(sampled[ch]["K_m"] >= whole[ch]["K_m"] * (1 - 1e-12)), ch
        assert np.all(sampled[ch]["K_M"] <= whole[ch]["K_M"] * (1 + 1e-12)), ch
    # with the range, the paper law's attitude certificate still holds (C grows, so it is harder)
    paper = a_priori_range(Params(), "paper", box=box)
    assert bool(paper["phi"]["holds"]) and float(paper["phi"]["C"]) > float(
        a_priori(Params(), "paper")["phi"]["C"]
    )
