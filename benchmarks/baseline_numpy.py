"""Independent numpy implementation of SPEC sections 1-9, vectorised over the batch.

Written from the spec, not from jaxquad (it imports nothing from the package), so that it can
serve both as the numpy speed baseline and as a second implementation in the tests. The time
loop is a Python loop; every operation acts on (N,) arrays, one per state component.

Supported: laws ``paper``, ``equivalent``, ``smc`` (v = -K sign(sigma) through the
equivalent control; gains ``K`` per channel) and ``st-implicit`` (Seeber & Andritsch's proper
implicit super-twisting, case by case, through the equivalent control); references ``attitude`` (eq 3.17, derivatives
typed by hand here, on purpose: jaxquad differentiates automatically), ``hover``, ``step``;
aerodynamic moment ``signed``/``paper``; w_max; U_M; dt_ctrl a multiple of dt; motor lag.
"""

from __future__ import annotations

import numpy as np

TABLE_II = dict(
    m=0.5,
    l=0.5,
    Ixx=0.005,
    Iyy=0.005,
    Izz=0.01,
    Jr=2.8385e-5,
    b=2.9e-5,
    d=3e-7,
    k1=0.3729,
    k2=0.3729,
    k3=0.3729,
    k4=5.56e-4,
    k5=5.56e-4,
    k6=5.56e-4,
    g=9.81,
)
TABLE_I = {"z": (60.0, 1.0), "phi": (15.0, 5.0), "theta": (15.0, 5.0), "psi": (5.0, 1.0)}
CH = ("z", "phi", "theta", "psi")


def reference(kind, t, setpoints=(1.0, 0.1, 0.1, 0.1)):
    """(r, dr, ddr), each a dict channel -> float, typed by hand from SPEC 8."""
    if kind == "attitude":
        a, da, dda = 0.174 * np.sin(t), 0.174 * np.cos(t), -0.174 * np.sin(t)
        return (
            {"z": 0.5 + t, "phi": a, "theta": a, "psi": a},
            {"z": 1.0, "phi": da, "theta": da, "psi": da},
            {"z": 0.0, "phi": dda, "theta": dda, "psi": dda},
        )
    z, phi, theta, psi = setpoints
    r = (
        {"z": z, "phi": 0.0, "theta": 0.0, "psi": 0.0}
        if kind == "hover"
        else {"z": z, "phi": phi, "theta": theta, "psi": psi}
    )
    zero = {c: 0.0 for c in CH}
    return r, zero, dict(zero)


def q(w, form):
    return w * np.abs(w) if form == "signed" else w * w


def derivatives(S, u1, u2, u3, u4, Wr, P, form, air=(0.0, 0.0, 0.0)):
    """SPEC 2 for arrays. S: list of 12 arrays. Returns a list of 12 arrays. ``air``: the
    wind's velocity (x, y, z) [m/s]; translational drag acts on the airspeed."""
    x, y, z, ph, th, ps, dx, dy, dz, dph, dth, dps = S
    cph, sph, cth, sth, cps, sps = (
        np.cos(ph),
        np.sin(ph),
        np.cos(th),
        np.sin(th),
        np.cos(ps),
        np.sin(ps),
    )
    m = P["m"]
    ddx = (cph * sth * cps + sph * sps) * u1 / m - P["k1"] / m * (dx - air[0])
    ddy = (cph * sth * sps - sph * cps) * u1 / m - P["k2"] / m * (dy - air[1])
    ddz = cph * cth * u1 / m - P["k3"] / m * (dz - air[2]) - P["g"]
    Ixx, Iyy, Izz = P["Ixx"], P["Iyy"], P["Izz"]
    ddph = (
        u2 / Ixx
        - P["Jr"] * Wr / Ixx * dth
        - (Izz - Iyy) / Ixx * dth * dps
        - P["k4"] / Ixx * q(dph, form)
    )
    ddth = (
        u3 / Iyy
        + P["Jr"] * Wr / Iyy * dph
        - (Ixx - Izz) / Iyy * dph * dps
        - P["k5"] / Iyy * q(dth, form)
    )
    ddps = u4 / Izz - (Iyy - Ixx) / Izz * dth * dph - P["k6"] / Izz * q(dps, form)
    return [dx, dy, dz, dph, dth, dps, ddx, ddy, ddz, ddph, ddth, ddps]


def _air(wind, t):
    """The wind's velocity (x, y, z) at time t: mean + 1-cosine gusts."""
    if wind is None:
        return (0.0, 0.0, 0.0)
    out = []
    for i, axis in enumerate("xyz"):
        v = np.asarray(wind.get("mean", (0.0, 0.0, 0.0))[i], float)
        start, duration, amp = wind.get("gust", {}).get(axis, (0.0, 1.0, 0.0))
        phase = (t - start) / duration
        inside = (phase >= 0) & (phase <= 1)
        out.append(v + np.where(inside, amp / 2 * (1 - np.cos(2 * np.pi * phase)), 0.0))
    return tuple(out)


def _with_payload(P, payload, t):
    """The plant's constants at time t, with the payload's mass and inertias from its t on."""
    if payload is None:
        return P
    on = t >= payload["t"]
    out = dict(P)
    for k in ("m", "Ixx", "Iyy", "Izz"):
        out[k] = P[k] + np.where(on, payload.get(k, 0.0), 0.0)
    return out


def _implicit_st(x, w, k1, k2, T):
    """One sample of the proper implicit super-twisting law (no saturation), case by case:
    returns (w_next, v)."""
    inside = np.abs(x) <= k2 * T * T
    delta = np.abs(x) - k2 * T * T
    root = np.zeros_like(x)
    out = ~inside
    root[out] = 2 * delta[out] / (T * k1 + np.sqrt((T * k1) ** 2 + 4 * delta[out]))
    v = np.where(inside, w - 2 * x / T, w - np.sign(x) * (2 * T * k2 + k1 * root))
    w_next = np.where(inside, w - x / T, w - T * k2 * np.sign(x))
    return w_next, v


def simulate(
    plant: dict,
    model: dict | None = None,
    gains: dict | None = None,
    T=10.0,
    dt=1e-3,
    dt_ctrl=None,
    law="equivalent",
    reference_kind="attitude",
    aero="signed",
    w_max=np.inf,
    u_max=None,
    c=3.0,
    tau_motor=0.0,
    K=None,
    dtype=np.float64,
    wind=None,
    eta=None,
    payload=None,
    latency=0,
):
    """Simulate N variants; plant/model values are floats or (N,) arrays.

    Flight realism (docs/realism.md), each optional: ``wind`` = {"mean": (vx, vy, vz),
    "gust": {axis: (start, duration, amp)}} [m/s, s], the air's velocity evaluated at each
    control sample and held; ``eta``: the four rotors' thrust efficiencies; ``payload`` =
    {"t", "m", "Ixx", "Iyy", "Izz"}: the plant's mass and inertias change from t on;
    ``latency``: the controller sees the state of that many control samples ago (the first
    one before then).

    Returns a dict of (N,) arrays: ``<ch>.<index>`` for ISE, IAE, ITSE, ITAE, MSE, effort,
    peak_u, chattering; ``peak_rpm``, ``diverged``, ``t_diverged``.
    """
    law = {"st-paper": "paper", "st-equivalent": "equivalent"}.get(law, law)
    model = dict(TABLE_II) if model is None else model
    gains = dict(TABLE_I) if gains is None else gains
    slope = c if isinstance(c, dict) else {ch: c for ch in CH}  # sliding slope per channel
    u_max = {ch: np.inf for ch in CH} if u_max is None else u_max
    dt_ctrl = dt if dt_ctrl is None else dt_ctrl
    sub = int(round(dt_ctrl / dt))
    n_ctrl = int(round(T / dt_ctrl))
    N = max(np.size(v) for v in list(plant.values()) + list(model.values()))
    P = {k: np.broadcast_to(np.asarray(v, dtype), (N,)) for k, v in plant.items()}
    M = {k: np.broadcast_to(np.asarray(v, dtype), (N,)) for k, v in model.items()}
    S = [np.zeros(N, dtype) for _ in range(12)]
    w_int = {ch: np.zeros(N, dtype) for ch in CH}
    hover = np.sqrt(M["m"] * M["g"] / (4 * M["b"]))
    rot = [hover.copy() for _ in range(4)]
    Wr_prev = np.zeros(N, dtype)
    acc = {
        f"{ch}.{k}": np.zeros(N, dtype)
        for ch in CH
        for k in ("ISE", "IAE", "ITSE", "ITAE", "effort", "peak_u", "tv")
    }
    last_u = {ch: np.zeros(N, dtype) for ch in CH}
    peak_w = np.zeros(N, dtype)
    alive = np.ones(N, bool)
    t_div = np.full(N, np.nan)
    idx = {"z": (2, 8), "phi": (3, 9), "theta": (4, 10), "psi": (5, 11)}
    keep = np.exp(-dt / np.maximum(tau_motor, 1e-30))
    step = 0
    history = []  # the state at each control sample (for the latency)
    eta = [1.0] * 4 if eta is None else eta
    for k in range(n_ctrl):
        t0 = k * dt_ctrl
        r, dr, ddr = reference(reference_kind, t0)
        history.append([s.copy() for s in S])
        seen = history[max(k - latency, 0)]
        x, y, z, ph, th, ps, dx, dy, dz, dph, dth, dps = seen
        air = _air(wind, t0)
        sigma, v = {}, {}
        for ch in CH:
            i, j = idx[ch]
            lam, alpha = gains[ch]
            sigma[ch] = slope[ch] * (r[ch] - seen[i]) + (dr[ch] - seen[j])
            if law == "smc":  # first-order sliding mode, v = -K sign(sigma)
                v[ch] = -K[ch] * np.sign(sigma[ch])
                continue
            if law == "st-implicit":
                # Seeber & Andritsch (2025) eq 13: the sliding case and the reaching cases
                w_next, v[ch] = _implicit_st(sigma[ch], w_int[ch], lam, alpha, dt_ctrl)
                w_int[ch] = np.where(alive, w_next, w_int[ch])
                continue
            sq = np.sign(sigma[ch]) * np.sqrt(np.abs(sigma[ch]))
            v[ch] = -lam * sq + w_int[ch]
            dw = np.where(np.abs(v[ch]) > u_max[ch], -v[ch], -alpha * np.sign(sigma[ch]))
            w_int[ch] = np.where(alive, w_int[ch] + dt_ctrl * dw, w_int[ch])
        if law == "paper":
            u = {ch: -v[ch] for ch in CH}
        else:
            Wr = Wr_prev
            h = {"z": slope["z"] * (dr["z"] - dz) + ddr["z"] + M["k3"] / M["m"] * dz + M["g"]}
            drift_ph = (
                -M["Jr"] * Wr / M["Ixx"] * dth
                - (M["Izz"] - M["Iyy"]) / M["Ixx"] * dth * dps
                - M["k4"] / M["Ixx"] * q(dph, aero)
            )
            drift_th = (
                M["Jr"] * Wr / M["Iyy"] * dph
                - (M["Ixx"] - M["Izz"]) / M["Iyy"] * dph * dps
                - M["k5"] / M["Iyy"] * q(dth, aero)
            )
            drift_ps = -(M["Iyy"] - M["Ixx"]) / M["Izz"] * dth * dph - M["k6"] / M["Izz"] * q(
                dps, aero
            )
            h["phi"] = slope["phi"] * (dr["phi"] - dph) + ddr["phi"] - drift_ph
            h["theta"] = slope["theta"] * (dr["theta"] - dth) + ddr["theta"] - drift_th
            h["psi"] = slope["psi"] * (dr["psi"] - dps) + ddr["psi"] - drift_ps
            g = {
                "z": -np.cos(ph) * np.cos(th) / M["m"],
                "phi": -1 / M["Ixx"],
                "theta": -1 / M["Iyy"],
                "psi": -1 / M["Izz"],
            }
            u = {ch: (v[ch] - h[ch]) / g[ch] for ch in CH}
        # mixer with the model's l, b, d; realisation with the plant's
        A, B, C, D = u["z"], u["phi"] / M["l"], u["theta"] / M["l"], u["psi"] / (M["d"] / M["b"])
        F = [
            ((A + D) / 2 - C) / 2,
            ((A - D) / 2 - B) / 2,
            ((A + D) / 2 + C) / 2,
            ((A - D) / 2 + B) / 2,
        ]
        cmd = [np.minimum(np.sqrt(np.maximum(f, 0) / M["b"]), w_max) for f in F]
        for jsub in range(sub):
            t = t0 + jsub * dt
            bad = (
                ~np.isfinite(sum(S))
                | (np.abs(S[3]) >= np.pi / 2)
                | (np.abs(S[4]) >= np.pi / 2)
                | (S[0] ** 2 + S[1] ** 2 + S[2] ** 2 > 1000.0**2)
            )
            newly = alive & bad
            t_div[newly] = step * dt
            alive &= ~bad
            rot_new = [cm + keep * (w - cm) for w, cm in zip(rot, cmd)]
            f = [e * P["b"] * w * w for e, w in zip(eta, rot_new)]
            ur = {
                "z": f[0] + f[1] + f[2] + f[3],
                "phi": P["l"] * (f[3] - f[1]),
                "theta": P["l"] * (f[2] - f[0]),
                "psi": P["d"] / P["b"] * (f[0] - f[1] + f[2] - f[3]),
            }
            Wr_now = rot_new[0] - rot_new[1] + rot_new[2] - rot_new[3]
            rj = reference(reference_kind, t)[0]
            wgt = np.where(alive, dt, 0.0)
            for ch in CH:
                e = rj[ch] - S[idx[ch][0]]
                acc[f"{ch}.ISE"] += wgt * e * e
                acc[f"{ch}.IAE"] += wgt * np.abs(e)
                acc[f"{ch}.ITSE"] += wgt * t * e * e
                acc[f"{ch}.ITAE"] += wgt * t * np.abs(e)
                acc[f"{ch}.effort"] += wgt * ur[ch] ** 2
                acc[f"{ch}.peak_u"] = np.where(
                    alive, np.maximum(acc[f"{ch}.peak_u"], np.abs(ur[ch])), acc[f"{ch}.peak_u"]
                )
                if step > 0:
                    acc[f"{ch}.tv"] += np.where(alive, np.abs(ur[ch] - last_u[ch]), 0.0)
                last_u[ch] = np.where(alive, ur[ch], last_u[ch])
            peak_w = np.where(alive, np.maximum(peak_w, np.maximum.reduce(rot_new)), peak_w)
            Pt = _with_payload(P, payload, t)
            k1 = derivatives(S, ur["z"], ur["phi"], ur["theta"], ur["psi"], Wr_now, Pt, aero, air)
            k2 = derivatives(
                [s + dt / 2 * a for s, a in zip(S, k1)],
                ur["z"],
                ur["phi"],
                ur["theta"],
                ur["psi"],
                Wr_now,
                Pt,
                aero,
                air,
            )
            k3 = derivatives(
                [s + dt / 2 * a for s, a in zip(S, k2)],
                ur["z"],
                ur["phi"],
                ur["theta"],
                ur["psi"],
                Wr_now,
                Pt,
                aero,
                air,
            )
            k4 = derivatives(
                [s + dt * a for s, a in zip(S, k3)],
                ur["z"],
                ur["phi"],
                ur["theta"],
                ur["psi"],
                Wr_now,
                Pt,
                aero,
                air,
            )
            S = [
                np.where(alive, s + dt / 6 * (a + 2 * b + 2 * cc + d), s)
                for s, a, b, cc, d in zip(S, k1, k2, k3, k4)
            ]
            rot = [np.where(alive, rn, ro) for rn, ro in zip(rot_new, rot)]
            Wr_prev = np.where(alive, Wr_now, Wr_prev)
            step += 1
    bad = ~np.isfinite(sum(S)) | (np.abs(S[3]) >= np.pi / 2) | (np.abs(S[4]) >= np.pi / 2)
    t_div[alive & bad] = T
    alive &= ~bad
    out = {}
    for ch in CH:
        for name in ("ISE", "IAE", "ITSE", "ITAE", "effort", "peak_u"):
            out[f"{ch}.{name}"] = acc[f"{ch}.{name}"]
        out[f"{ch}.MSE"] = acc[f"{ch}.ISE"] / T
        out[f"{ch}.chattering"] = acc[f"{ch}.tv"] / T
    out["peak_rpm"] = peak_w * 60 / (2 * np.pi)
    out["diverged"] = ~alive
    out["t_diverged"] = t_div
    return out
