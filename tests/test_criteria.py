"""Criteria of the normalised super-twisting loop against known values and each other."""

import numpy as np
import pytest

from jaxquad.stability.criteria import (
    boundary_a,
    contraction_ratio,
    load_table,
    lyapunov_holds,
    worst_case_holds,
    worst_case_ratio,
)


def test_worst_case_ratio_reference_values():
    r = contraction_ratio(
        np.array([1.5, 0.99 - 0.05, 0.99 + 0.05]), np.array([1.1, 1.1, 1.1]), dt=2e-4, t_max=60
    )
    assert r[0] == pytest.approx(0.54, abs=0.01)  # classic tuning (1.5, 1.1)
    assert r[1] > 1 > r[2]  # boundary near k1/sqrt(L) = 0.99


def test_shipped_table_reproduces_the_reference_values_and_homogeneity():
    table = load_table()
    assert worst_case_ratio(1.5, 1.1, 1.0, table) == pytest.approx(0.54, abs=0.02)
    assert boundary_a(1.1, table) == pytest.approx(0.99, abs=0.03)
    # homogeneity: (k1, k2, L) and (s k1, s^2 k2, s^2 L) give the same r
    assert worst_case_ratio(3.0, 4.4, 4.0, table) == pytest.approx(
        worst_case_ratio(1.5, 1.1, 1.0, table)
    )
    assert not worst_case_holds(5.0, 0.9, 1.0, table)  # k2 <= L is never enough


def test_lyapunov_closed_form():
    assert lyapunov_holds(1.0, 5.01, 1.0) and not lyapunov_holds(1.0, 4.99, 1.0)
    assert not lyapunov_holds(0.0, 100.0, 1.0)


def test_lyapunov_certified_gains_are_never_contradicted_by_the_worst_case():
    # a sufficient condition must be inside the exact (worst-case) region
    a, b, r = load_table()
    A, B = np.meshgrid(a, b, indexing="ij")
    cert = lyapunov_holds(A, B, 1.0)
    assert cert.any()
    assert np.all(r[cert] < 1), (A[cert & (r >= 1)], B[cert & (r >= 1)])


def test_certified_loops_converge_under_other_bounded_perturbations():
    # simulate the normalised loop with |D| <= L of several shapes; every certified (k1, k2)
    # must bring x1 and x2 to (near) zero
    rng = np.random.default_rng(0)
    a, b, r = load_table()
    dt, steps = 1e-3, 40_000
    for k1, k2 in [(1.5, 1.1), (1.2, 2.0), (2.5, 1.3)]:
        assert worst_case_holds(k1, k2, 1.0)
        for shape in ("sin", "square", "random"):
            x1, x2 = 1.0, 0.0
            w = rng.uniform(0.5, 5.0)
            for i in range(steps):
                t = i * dt
                D = {
                    "sin": np.sin(w * t),
                    "square": np.sign(np.sin(w * t)),
                    "random": rng.uniform(-1, 1),
                }[shape]
                x1, x2 = (
                    x1 + dt * (-k1 * np.sqrt(abs(x1)) * np.sign(x1) + x2),
                    x2 + dt * (-k2 * np.sign(x1) + D),
                )
            assert abs(x1) < 1e-2 and abs(x2) < 0.1, (k1, k2, shape, x1, x2)
