"""Compiled scalar baseline: SPEC 1-9 as a numba loop, ``prange`` over variants.

Independent of jaxquad (imports nothing from it). One variant per iteration of the parallel
loop; the time loop uses only scalar locals, so nothing is allocated inside it. Scope: the
attitude reference (eq 3.17, derivatives by hand), dt = dt_ctrl, both laws, signed or paper
aerodynamic moment, w_max, no motor lag, U_M = inf: the benchmark workload and the checks.

Inputs are (N, 15) arrays of plant and model constants in the column order of ``COLUMNS``;
the output is an (N, 4, 6) array of per-channel indices (ISE, IAE, ITSE, ITAE, effort,
peak_u) and an (N,) array of divergence times (NaN: none).
"""

from __future__ import annotations

import math

import numba
import numpy as np

COLUMNS = ("m", "l", "Ixx", "Iyy", "Izz", "Jr", "b", "d", "k1", "k2", "k3", "k4", "k5", "k6", "g")
INDICES = ("ISE", "IAE", "ITSE", "ITAE", "effort", "peak_u")


@numba.njit(inline="always")
def _q(w, signed):
    return w * abs(w) if signed else w * w


@numba.njit(inline="always")
def _f(ph, th, ps, dx, dy, dz, dph, dth, dps, u1, u2, u3, u4, Wr, P, signed):
    m, Ixx, Iyy, Izz, Jr = P[0], P[2], P[3], P[4], P[5]
    cph, sph, cth, sth = math.cos(ph), math.sin(ph), math.cos(th), math.sin(th)
    cps, sps = math.cos(ps), math.sin(ps)
    ddx = (cph * sth * cps + sph * sps) * u1 / m - P[8] / m * dx
    ddy = (cph * sth * sps - sph * cps) * u1 / m - P[9] / m * dy
    ddz = cph * cth * u1 / m - P[10] / m * dz - P[14]
    ddph = (
        u2 / Ixx
        - Jr * Wr / Ixx * dth
        - (Izz - Iyy) / Ixx * dth * dps
        - P[11] / Ixx * _q(dph, signed)
    )
    ddth = (
        u3 / Iyy
        + Jr * Wr / Iyy * dph
        - (Ixx - Izz) / Iyy * dph * dps
        - P[12] / Iyy * _q(dth, signed)
    )
    ddps = u4 / Izz - (Iyy - Ixx) / Izz * dth * dph - P[13] / Izz * _q(dps, signed)
    return ddx, ddy, ddz, ddph, ddth, ddps


@numba.njit(parallel=True, fastmath=False)
def simulate(plant, model, gains, n_steps, dt, equivalent, signed, w_max, c):
    """plant, model: (N, 15); gains: (4, 2) lambda, alpha per channel z, phi, theta, psi."""
    N = plant.shape[0]
    out = np.zeros((N, 4, 6))
    t_div = np.full(N, np.nan)
    for n in numba.prange(N):
        P = plant[n]
        M = model[n]
        x = y = z = ph = th = ps = 0.0
        dx = dy = dz = dph = dth = dps = 0.0
        w0 = w1 = w2 = w3 = 0.0
        Wr_prev = 0.0
        for k in range(n_steps):
            t = k * dt
            if (
                not (math.isfinite(x + y + z + ph + th + ps + dx + dy + dz + dph + dth + dps))
                or abs(ph) >= math.pi / 2
                or abs(th) >= math.pi / 2
                or x * x + y * y + z * z > 1.0e6
            ):
                t_div[n] = t
                break
            a = 0.174 * math.sin(t)
            da = 0.174 * math.cos(t)
            dda = -a
            rz, drz = 0.5 + t, 1.0
            # sliding variables and super-twisting, one channel at a time
            s0 = c * (rz - z) + (drz - dz)
            s1 = c * (a - ph) + (da - dph)
            s2 = c * (a - th) + (da - dth)
            s3 = c * (a - ps) + (da - dps)
            v0 = -gains[0, 0] * math.copysign(math.sqrt(abs(s0)), s0) * (s0 != 0) + w0
            v1 = -gains[1, 0] * math.copysign(math.sqrt(abs(s1)), s1) * (s1 != 0) + w1
            v2 = -gains[2, 0] * math.copysign(math.sqrt(abs(s2)), s2) * (s2 != 0) + w2
            v3 = -gains[3, 0] * math.copysign(math.sqrt(abs(s3)), s3) * (s3 != 0) + w3
            w0 -= dt * gains[0, 1] * np.sign(s0)
            w1 -= dt * gains[1, 1] * np.sign(s1)
            w2 -= dt * gains[2, 1] * np.sign(s2)
            w3 -= dt * gains[3, 1] * np.sign(s3)
            if equivalent:
                mm, Ixx, Iyy, Izz, Jr = M[0], M[2], M[3], M[4], M[5]
                h0 = c * (drz - dz) + 0.0 + M[10] / mm * dz + M[14]
                dr_ph = (
                    -Jr * Wr_prev / Ixx * dth
                    - (Izz - Iyy) / Ixx * dth * dps
                    - M[11] / Ixx * _q(dph, signed)
                )
                dr_th = (
                    Jr * Wr_prev / Iyy * dph
                    - (Ixx - Izz) / Iyy * dph * dps
                    - M[12] / Iyy * _q(dth, signed)
                )
                dr_ps = -(Iyy - Ixx) / Izz * dth * dph - M[13] / Izz * _q(dps, signed)
                h1 = c * (da - dph) + dda - dr_ph
                h2 = c * (da - dth) + dda - dr_th
                h3 = c * (da - dps) + dda - dr_ps
                u1 = (v0 - h0) / (-math.cos(ph) * math.cos(th) / mm)
                u2 = (v1 - h1) / (-1.0 / Ixx)
                u3 = (v2 - h2) / (-1.0 / Iyy)
                u4 = (v3 - h3) / (-1.0 / Izz)
            else:
                u1, u2, u3, u4 = -v0, -v1, -v2, -v3
            # mixer: model l, b, d in; plant l, b, d out; speeds clipped to [0, w_max]
            A, B, C, D = u1, u2 / M[1], u3 / M[1], u4 / (M[7] / M[6])
            F1, F2 = ((A + D) / 2 - C) / 2, ((A - D) / 2 - B) / 2
            F3, F4 = ((A + D) / 2 + C) / 2, ((A - D) / 2 + B) / 2
            r1 = min(math.sqrt(max(F1, 0.0) / M[6]), w_max)
            r2 = min(math.sqrt(max(F2, 0.0) / M[6]), w_max)
            r3 = min(math.sqrt(max(F3, 0.0) / M[6]), w_max)
            r4 = min(math.sqrt(max(F4, 0.0) / M[6]), w_max)
            f1, f2, f3, f4 = P[6] * r1 * r1, P[6] * r2 * r2, P[6] * r3 * r3, P[6] * r4 * r4
            U1, U2, U3 = f1 + f2 + f3 + f4, P[1] * (f4 - f2), P[1] * (f3 - f1)
            U4 = P[7] / P[6] * (f1 - f2 + f3 - f4)
            Wr = r1 - r2 + r3 - r4
            # indices on the sampled errors (rectangle rule)
            e = (rz - z, a - ph, a - th, a - ps)
            U = (U1, U2, U3, U4)
            for i in range(4):
                out[n, i, 0] += e[i] * e[i] * dt
                out[n, i, 1] += abs(e[i]) * dt
                out[n, i, 2] += t * e[i] * e[i] * dt
                out[n, i, 3] += t * abs(e[i]) * dt
                out[n, i, 4] += U[i] * U[i] * dt
                out[n, i, 5] = max(out[n, i, 5], abs(U[i]))
            # RK4 on the 12 states (positions enter only through their rates)
            a1 = _f(ph, th, ps, dx, dy, dz, dph, dth, dps, U1, U2, U3, U4, Wr, P, signed)
            h = 0.5 * dt
            a2 = _f(
                ph + h * dph,
                th + h * dth,
                ps + h * dps,
                dx + h * a1[0],
                dy + h * a1[1],
                dz + h * a1[2],
                dph + h * a1[3],
                dth + h * a1[4],
                dps + h * a1[5],
                U1,
                U2,
                U3,
                U4,
                Wr,
                P,
                signed,
            )
            a3 = _f(
                ph + h * (dph + h * a1[3]),
                th + h * (dth + h * a1[4]),
                ps + h * (dps + h * a1[5]),
                dx + h * a2[0],
                dy + h * a2[1],
                dz + h * a2[2],
                dph + h * a2[3],
                dth + h * a2[4],
                dps + h * a2[5],
                U1,
                U2,
                U3,
                U4,
                Wr,
                P,
                signed,
            )
            a4 = _f(
                ph + dt * (dph + h * a2[3]),
                th + dt * (dth + h * a2[4]),
                ps + dt * (dps + h * a2[5]),
                dx + dt * a3[0],
                dy + dt * a3[1],
                dz + dt * a3[2],
                dph + dt * a3[3],
                dth + dt * a3[4],
                dps + dt * a3[5],
                U1,
                U2,
                U3,
                U4,
                Wr,
                P,
                signed,
            )
            # position and angle stages: rates at the four stages
            vx = (dx, dx + h * a1[0], dx + h * a2[0], dx + dt * a3[0])
            vy = (dy, dy + h * a1[1], dy + h * a2[1], dy + dt * a3[1])
            vz = (dz, dz + h * a1[2], dz + h * a2[2], dz + dt * a3[2])
            vph = (dph, dph + h * a1[3], dph + h * a2[3], dph + dt * a3[3])
            vth = (dth, dth + h * a1[4], dth + h * a2[4], dth + dt * a3[4])
            vps = (dps, dps + h * a1[5], dps + h * a2[5], dps + dt * a3[5])
            s6 = dt / 6.0
            x += s6 * (vx[0] + 2 * vx[1] + 2 * vx[2] + vx[3])
            y += s6 * (vy[0] + 2 * vy[1] + 2 * vy[2] + vy[3])
            z += s6 * (vz[0] + 2 * vz[1] + 2 * vz[2] + vz[3])
            ph += s6 * (vph[0] + 2 * vph[1] + 2 * vph[2] + vph[3])
            th += s6 * (vth[0] + 2 * vth[1] + 2 * vth[2] + vth[3])
            ps += s6 * (vps[0] + 2 * vps[1] + 2 * vps[2] + vps[3])
            dx += s6 * (a1[0] + 2 * a2[0] + 2 * a3[0] + a4[0])
            dy += s6 * (a1[1] + 2 * a2[1] + 2 * a3[1] + a4[1])
            dz += s6 * (a1[2] + 2 * a2[2] + 2 * a3[2] + a4[2])
            dph += s6 * (a1[3] + 2 * a2[3] + 2 * a3[3] + a4[3])
            dth += s6 * (a1[4] + 2 * a2[4] + 2 * a3[4] + a4[4])
            dps += s6 * (a1[5] + 2 * a2[5] + 2 * a3[5] + a4[5])
            Wr_prev = Wr
    return out, t_div


def run(
    plant: dict,
    model: dict | None = None,
    gains=None,
    T=10.0,
    dt=1e-3,
    law="equivalent",
    aero="signed",
    w_max=np.inf,
    c=3.0,
):
    """Dict front end like :func:`baseline_numpy.simulate`: (N,) arrays per ``<ch>.<index>``."""
    from baseline_numpy import CH, TABLE_I, TABLE_II

    model = dict(TABLE_II) if model is None else model
    gains = TABLE_I if gains is None else gains
    N = max(np.size(v) for v in list(plant.values()) + list(model.values()))
    P = np.stack([np.broadcast_to(np.asarray(plant[k], float), (N,)) for k in COLUMNS], axis=1)
    M = np.stack([np.broadcast_to(np.asarray(model[k], float), (N,)) for k in COLUMNS], axis=1)
    G = np.array([gains[ch] for ch in CH], float)
    out, t_div = simulate(
        np.ascontiguousarray(P),
        np.ascontiguousarray(M),
        G,
        int(round(T / dt)),
        dt,
        law == "equivalent",
        aero == "signed",
        float(w_max),
        c,
    )
    res = {
        f"{ch}.{name}": out[:, i, j] for i, ch in enumerate(CH) for j, name in enumerate(INDICES)
    }
    res["t_diverged"] = t_div
    return res
