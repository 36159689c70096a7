"""Stability criteria of the normalised super-twisting loop (SPEC 10).

The normalised loop, with a perturbation |D(t)| <= L::

    dx1 = -k1 |x1|^(1/2) sign(x1) + x2
    dx2 = -k2 sign(x1) + D(t)

Criteria, from the most conservative to exact:

* **Lyapunov** (Moreno & Osorio 2012, with only this perturbation): k1 > 0 and
  k2 > 3 L + 2 L^2 / k1^2  (:func:`lyapunov_holds`).
* **Worst case** (Seeber & Horn): k2 > L is necessary; the loop converges iff the trajectory
  under the worst perturbation D = L sign(dx1) shrinks over a half turn: the ratio r of |x2|
  at successive crossings of x1 = 0 is below 1. By homogeneity (x1 -> s^2 x1, x2 -> s x2,
  t -> s t) r depends only on a = k1/sqrt(L) and b = k2/L, so one table, computed once by
  simulation (:func:`contraction_ratio`, :func:`build_table`), serves every variant through
  bilinear interpolation (:func:`worst_case_ratio`). The table ships as
  ``jaxquad/data/worst_case_r.csv``; ``jaxquad stability-table`` regenerates it.

Reference values (SPEC 10): r(1.5, 1.1) ~ 0.54; at b = 1.1 the boundary r = 1 is at
a ~ 0.99.
"""

from __future__ import annotations

import os

import jax
import jax.numpy as jnp
import numpy as np

from jaxquad._xla.precision import float64

TABLE_PATH = os.path.join(os.path.dirname(os.path.dirname(__file__)), "data", "worst_case_r.csv")


def lyapunov_holds(k1, k2, L):
    """Moreno & Osorio (2012): k1 > 0 and k2 > 3 L + 2 L^2 / k1^2 (elementwise)."""
    k1, k2, L = np.asarray(k1, float), np.asarray(k2, float), np.asarray(L, float)
    with np.errstate(divide="ignore"):
        return (k1 > 0) & (k2 > 3 * L + 2 * L * L / np.where(k1 > 0, k1 * k1, np.nan))


def _rhs(x1, x2, a, b):
    """Normalised loop (L = 1) under the worst perturbation D = sign(dx1)."""
    dx1 = -a * jnp.sqrt(jnp.abs(x1)) * jnp.sign(x1) + x2
    return dx1, -b * jnp.sign(x1) + jnp.sign(dx1)


def contraction_ratio(a, b, dt: float = 2e-4, t_max: float = 200.0):
    """r(a, b): |x2| after a half turn from (x1, x2) = (0, 1) under the worst perturbation.

    Integrated with classic RK4 at step ``dt`` (the right-hand side switches, so the result
    is accurate to about dt); the crossing of x1 = 0 from above is located by linear
    interpolation. Returns inf where no crossing happens within ``t_max`` (b <= 1: the
    perturbation overpowers the integral gain and x1 never returns).

    Args:
        a, b: arrays of k1/sqrt(L) and k2/L (same shape).
    """
    with float64():  # the half turn is ~1e6 steps: float64 sums
        return _contraction_ratio(np.asarray(a, float), np.asarray(b, float), dt, t_max)


def _contraction_ratio(a, b, dt: float, t_max: float) -> np.ndarray:
    a = jnp.asarray(a, jnp.float64)
    b = jnp.asarray(b, jnp.float64)
    n = int(t_max / dt)

    def one(ai, bi):
        def step(c, _):
            x1, x2, done, r = c
            k1 = _rhs(x1, x2, ai, bi)
            k2 = _rhs(x1 + 0.5 * dt * k1[0], x2 + 0.5 * dt * k1[1], ai, bi)
            k3 = _rhs(x1 + 0.5 * dt * k2[0], x2 + 0.5 * dt * k2[1], ai, bi)
            k4 = _rhs(x1 + dt * k3[0], x2 + dt * k3[1], ai, bi)
            n1 = x1 + dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            n2 = x2 + dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
            cross = (~done) & (x1 > 0) & (n1 <= 0)
            frac = x1 / jnp.where(cross, x1 - n1, 1.0)
            r_now = jnp.abs(x2 + frac * (n2 - x2))
            return (
                jnp.where(done, x1, n1),
                jnp.where(done, x2, n2),
                done | cross,
                jnp.where(cross, r_now, r),
            ), None

        # start just inside x1 > 0 so that the first step does not count as a crossing
        init = (jnp.asarray(1e-12), jnp.asarray(1.0), jnp.asarray(False), jnp.asarray(jnp.inf))
        x1, x2, done, r = jax.lax.scan(step, init, None, length=n)[0]
        return jnp.where(done, r, jnp.inf)

    return np.asarray(jax.jit(jax.vmap(one))(a.ravel(), b.ravel())).reshape(np.shape(a))


def build_table(
    a_values=None, b_values=None, dt: float = 2e-4
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """r on a grid of a = k1/sqrt(L) (rows) and b = k2/L (columns).

    The half turn from (0, 1) lasts about 1/(b - 1) + 1/(b + 1) + (time near x1 = 0), so the
    horizon is set from the smallest b.
    """
    a_values = np.round(np.linspace(0.1, 4.0, 40), 6) if a_values is None else np.asarray(a_values)
    b_values = (
        np.round(np.r_[1.02, 1.05, np.linspace(1.1, 2.0, 10), np.linspace(2.25, 6.0, 16)], 6)
        if b_values is None
        else np.asarray(b_values)
    )
    A, B = np.meshgrid(a_values, b_values, indexing="ij")
    t_max = 3.0 / (float(np.min(b_values)) - 1.0) + 20.0
    return a_values, b_values, contraction_ratio(A, B, dt=dt, t_max=t_max)


#: First words of the table file (how ``jaxquad stability-table`` knows a file is its own).
TABLE_HEADER = "# worst-case contraction ratio"


def write_table(path: str = TABLE_PATH, **kwargs) -> str:
    """Compute the table and write it as CSV: header row of b values, first column a."""
    a, b, r = build_table(**kwargs)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "w") as fh:
        fh.write(TABLE_HEADER + " r(a = k1/sqrt(L), b = k2/L) of the super-twisting\n")
        fh.write(
            "# loop (SPEC 10); rows a, columns b; inf = no return. `jaxquad stability-table`.\n"
        )
        fh.write("a\\b," + ",".join(f"{v:g}" for v in b) + "\n")
        for ai, row in zip(a, r):
            fh.write(
                f"{ai:g},"
                + ",".join("inf" if not np.isfinite(v) else f"{v:.6g}" for v in row)
                + "\n"
            )
    return path


def load_table(path: str = TABLE_PATH):
    """(a, b, r) from the shipped CSV."""
    rows = [line.strip().split(",") for line in open(path) if not line.startswith("#")]
    b = np.array([float(v) for v in rows[0][1:]])
    a = np.array([float(r[0]) for r in rows[1:]])
    r = np.array([[float(v) for v in r[1:]] for r in rows[1:]])
    return a, b, r


def worst_case_ratio(k1, k2, L, table=None):
    """Interpolated r for gains k1, k2 and bound L (elementwise; inf where k2 <= L).

    Outside the table's a range the nearest row is used (r falls with a there); above its b
    range the last column (conservative: r falls with b).
    """
    a_grid, b_grid, r_grid = load_table() if table is None else table
    k1, k2, L = np.broadcast_arrays(
        np.asarray(k1, float), np.asarray(k2, float), np.asarray(L, float)
    )
    with np.errstate(divide="ignore", invalid="ignore"):
        a = np.where(L > 0, k1 / np.sqrt(L), np.inf)
        b = np.where(L > 0, k2 / L, np.inf)
    ac = np.clip(a, a_grid[0], a_grid[-1])
    bc = np.clip(b, b_grid[0], b_grid[-1])
    i = np.clip(np.searchsorted(a_grid, ac) - 1, 0, len(a_grid) - 2)
    j = np.clip(np.searchsorted(b_grid, bc) - 1, 0, len(b_grid) - 2)
    ta = (ac - a_grid[i]) / (a_grid[i + 1] - a_grid[i])
    tb = (bc - b_grid[j]) / (b_grid[j + 1] - b_grid[j])
    r00, r10 = r_grid[i, j], r_grid[i + 1, j]
    r01, r11 = r_grid[i, j + 1], r_grid[i + 1, j + 1]
    with np.errstate(invalid="ignore"):
        r = (1 - ta) * (1 - tb) * r00 + ta * (1 - tb) * r10 + (1 - ta) * tb * r01 + ta * tb * r11
    r = np.where(
        np.isfinite(r00) & np.isfinite(r10) & np.isfinite(r01) & np.isfinite(r11),
        r,
        np.where(ta < 0.5, np.where(tb < 0.5, r00, r01), np.where(tb < 0.5, r10, r11)),
    )
    r = np.where(b <= 1, np.inf, r)
    return np.where(L == 0, 0.0, r)


def worst_case_holds(k1, k2, L, table=None):
    """Worst-case criterion: k2 > L and r < 1."""
    return np.asarray(worst_case_ratio(k1, k2, L, table)) < 1.0


def boundary_a(b: float, table=None) -> float:
    """Smallest a = k1/sqrt(L) with r(a, b) < 1 on the table (linear interpolation)."""
    a_grid = (load_table() if table is None else table)[0]
    fine = np.linspace(a_grid[0], a_grid[-1], 2000)
    r = worst_case_ratio(fine, b, 1.0, table)
    idx = np.nonzero(r < 1)[0]
    return float(fine[idx[0]]) if len(idx) else float("inf")
