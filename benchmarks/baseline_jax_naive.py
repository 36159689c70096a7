"""A straightforward JAX rollout of the standard workload: the reference point of issue 5.

What a first JAX port of SPEC 1-9 looks like, written independently of jaxquad: one vehicle
per call with its state as a 12-vector (``jnp.stack`` inside the step), ``jnp.sin``/``jnp.cos``,
the indices as a (4, 6) array in the carry, ``jax.vmap`` over plants, ``lax.scan`` over time,
``jax.jit`` around it. Supports only the benchmark's configuration: law ``equivalent``,
``attitude`` reference, signed drag, dt_ctrl = dt, no rotor limit, no motor lag, Table I
gains, c = 3, model = Table II. jaxquad runs the same workload several times faster (the
reasons are in benchmarks/README.md).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from baseline_numpy import TABLE_I, TABLE_II

LAM = jnp.array([TABLE_I[ch][0] for ch in ("z", "phi", "theta", "psi")])
ALPHA = jnp.array([TABLE_I[ch][1] for ch in ("z", "phi", "theta", "psi")])
C = 3.0
M = TABLE_II


def derivative(s, u, Wr, p):
    """SPEC 2; s (12,), u (4,), p (7,) = m, k1..k6. Returns (12,)."""
    x, y, z, ph, th, ps, dx, dy, dz, dph, dth, dps = s
    m, k1, k2, k3, k4, k5, k6 = p
    Ixx, Iyy, Izz, Jr = M["Ixx"], M["Iyy"], M["Izz"], M["Jr"]
    ddx = (jnp.cos(ph) * jnp.sin(th) * jnp.cos(ps) + jnp.sin(ph) * jnp.sin(ps)) * u[
        0
    ] / m - k1 / m * dx
    ddy = (jnp.cos(ph) * jnp.sin(th) * jnp.sin(ps) - jnp.sin(ph) * jnp.cos(ps)) * u[
        0
    ] / m - k2 / m * dy
    ddz = jnp.cos(ph) * jnp.cos(th) * u[0] / m - k3 / m * dz - M["g"]
    ddph = (
        u[1] / Ixx
        - Jr * Wr / Ixx * dth
        - (Izz - Iyy) / Ixx * dth * dps
        - k4 / Ixx * dph * jnp.abs(dph)
    )
    ddth = (
        u[2] / Iyy
        + Jr * Wr / Iyy * dph
        - (Ixx - Izz) / Iyy * dph * dps
        - k5 / Iyy * dth * jnp.abs(dth)
    )
    ddps = u[3] / Izz - (Iyy - Ixx) / Izz * dth * dph - k6 / Izz * dps * jnp.abs(dps)
    return jnp.stack([dx, dy, dz, dph, dth, dps, ddx, ddy, ddz, ddph, ddth, ddps])


def step(carry, k, p, dt):
    s, w, Wr, acc, last_u, alive, t_div = carry
    t = k * dt
    a, da, dda = 0.174 * jnp.sin(t), 0.174 * jnp.cos(t), -0.174 * jnp.sin(t)
    r = jnp.stack([0.5 + t, a, a, a])
    dr = jnp.stack([1.0, da, da, da])
    ddr = jnp.stack([0.0, dda, dda, dda])
    y, dy = s[2:6], s[8:12]
    sigma = C * (r - y) + (dr - dy)
    v = -LAM * jnp.sign(sigma) * jnp.sqrt(jnp.abs(sigma)) + w
    w = jnp.where(alive, w - dt * ALPHA * jnp.sign(sigma), w)
    dph, dth, dps = s[9], s[10], s[11]
    Ixx, Iyy, Izz, Jr = M["Ixx"], M["Iyy"], M["Izz"], M["Jr"]
    drift = jnp.stack(
        [
            -Jr * Wr / Ixx * dth
            - (Izz - Iyy) / Ixx * dth * dps
            - M["k4"] / Ixx * dph * jnp.abs(dph),
            Jr * Wr / Iyy * dph
            - (Ixx - Izz) / Iyy * dph * dps
            - M["k5"] / Iyy * dth * jnp.abs(dth),
            -(Iyy - Ixx) / Izz * dth * dph - M["k6"] / Izz * dps * jnp.abs(dps),
        ]
    )
    h = jnp.concatenate(
        [
            jnp.stack([C * (dr[0] - s[8]) + ddr[0] + M["k3"] / M["m"] * s[8] + M["g"]]),
            C * (dr[1:] - dy[1:]) + ddr[1:] - drift,
        ]
    )
    g = jnp.stack([-jnp.cos(s[3]) * jnp.cos(s[4]) / M["m"], -1 / Ixx, -1 / Iyy, -1 / Izz])
    u_cmd = (v - h) / g
    A, B, Cc, D = u_cmd[0], u_cmd[1] / M["l"], u_cmd[2] / M["l"], u_cmd[3] / (M["d"] / M["b"])
    F = jnp.stack(
        [
            ((A + D) / 2 - Cc) / 2,
            ((A - D) / 2 - B) / 2,
            ((A + D) / 2 + Cc) / 2,
            ((A - D) / 2 + B) / 2,
        ]
    )
    rot = jnp.sqrt(jnp.maximum(F, 0) / M["b"])
    f = M["b"] * rot * rot
    u = jnp.stack(
        [
            f.sum(),
            M["l"] * (f[3] - f[1]),
            M["l"] * (f[2] - f[0]),
            M["d"] / M["b"] * (f[0] - f[1] + f[2] - f[3]),
        ]
    )
    Wr_now = rot[0] - rot[1] + rot[2] - rot[3]
    e = r - y
    wgt = jnp.where(alive, dt, 0.0)
    acc = acc + wgt * jnp.stack(
        [
            e * e,
            jnp.abs(e),
            t * e * e,
            t * jnp.abs(e),
            u * u,
            jnp.where(k > 0, jnp.abs(u - last_u), 0.0) / dt,
        ],
        axis=1,
    )
    k1 = derivative(s, u, Wr_now, p)
    k2 = derivative(s + dt / 2 * k1, u, Wr_now, p)
    k3 = derivative(s + dt / 2 * k2, u, Wr_now, p)
    k4 = derivative(s + dt * k3, u, Wr_now, p)
    s_new = jnp.where(alive, s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4), s)
    bad = (
        ~jnp.all(jnp.isfinite(s_new))
        | (jnp.abs(s_new[3]) >= jnp.pi / 2)
        | (jnp.abs(s_new[4]) >= jnp.pi / 2)
    )
    t_div = jnp.where(alive & bad, t + dt, t_div)
    return (s_new, w, jnp.where(alive, Wr_now, Wr), acc, u, alive & ~bad, t_div), None


def rollout(p, n_steps, dt):
    """One vehicle; p (7,) = m, k1..k6. Returns the (4, 6) accumulators, alive, t_diverged."""
    dtype = p.dtype
    carry = (
        jnp.zeros(12, dtype),
        jnp.zeros(4, dtype),
        jnp.zeros((), dtype),
        jnp.zeros((4, 6), dtype),
        jnp.zeros(4, dtype),
        jnp.asarray(True),
        jnp.asarray(jnp.nan, dtype),
    )
    ks = jnp.arange(n_steps).astype(dtype)
    out, _ = jax.lax.scan(lambda c, k: step(c, k, p, dt), carry, ks)
    return out[3], out[5], out[6]


def run(plant: dict, T=10.0, dt=1e-3, dtype=np.float32):
    """Indices of N plants: dict ``<ch>.<ISE|IAE|ITSE|ITAE|effort|chattering>`` -> (N,)."""
    p = jnp.asarray(
        np.stack(
            [
                np.broadcast_to(plant[k], np.shape(plant["m"]))
                for k in ("m", "k1", "k2", "k3", "k4", "k5", "k6")
            ],
            axis=1,
        ),
        dtype,
    )
    acc, alive, t_div = _batched(p, int(round(T / dt)), dt)
    acc = np.asarray(acc)
    out = {
        f"{ch}.{name}": acc[:, i, j]
        for i, ch in enumerate(("z", "phi", "theta", "psi"))
        for j, name in enumerate(("ISE", "IAE", "ITSE", "ITAE", "effort", "chattering"))
    }
    for ch in ("z", "phi", "theta", "psi"):
        out[f"{ch}.chattering"] = out[f"{ch}.chattering"] / T  # total variation per second
    out["diverged"] = ~np.asarray(alive)
    return out


_batched = jax.jit(jax.vmap(rollout, in_axes=(0, None, None)), static_argnums=(1, 2))
