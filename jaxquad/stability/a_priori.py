"""A-priori bounds for condition (3.4) over a box of states (SPEC 10), per channel.

Box (:class:`Box`): |phi|, |theta| <= angle; |dphi|, |dtheta|, |dpsi| <= rate; |dz| <= dz;
|Wr| <= Wr (residual rotor speed, also for the previous interval's value); |v| <= U_M in
every channel; the reference's |dr|, |ddr|, |dddr| (:func:`reference_bounds`). Each variant's
plant and model constants are taken as they are (vectorised over variants: any leaf may be an
(N,) array); a parameter *range* is covered by sweeping it.

Notation (SPEC 5): a2 = Jr/Ixx, a3 = (Izz - Iyy)/Ixx, a5 = Jr/Iyy, a6 = (Ixx - Izz)/Iyy,
a8 = (Iyy - Ixx)/Izz; drift D_phi = -a2 Wr dtheta - a3 dtheta dpsi - k4/Ixx q(dphi) (eq 2.20),
D_theta = a5 Wr dphi - a6 dphi dpsi - k5/Iyy q(dtheta) (2.21),
D_psi = -a8 dtheta dphi - k6/Izz q(dpsi) (2.22); |q(w)| <= w^2 and |q'(w)| <= 2|w|.
Inputs and Wr are held over a control interval (ZOH, SPEC 7), so dWr/dt = 0 between
samples; the bounds are those of the continuous-time assumptions (3.2).

``law = "paper"`` (k = |gu|, h = h of the plant):

* z: k = cphi cth / m, so K_M = 1/m, K_m = cos(angle)^2 / m and
  |dk| = |sphi cth dphi + cphi sth dth| / m <= 2 sin(angle) rate / m.
  h = c (dr - dz) + ddr + k3/m dz + g (eq 3.7 corrected) gives
  |h| <= c (|dr| + dz) + |ddr| + k3/m dz + g, and
  dh = c ddr + dddr - (c - k3/m) ddz with ddz = cphi cth u1/m - k3/m dz - g (2.19), |u1| <= U_M:
  |dh| <= c |ddr| + |dddr| + |c - k3/m| (U_M/m + k3/m dz + g).
  The last term alone gives C >= (c - k3/m) g ~ 22 for Table II: alpha_z > ~11.8 is necessary.
* phi (theta, psi alike, with their constants): k = 1/Ixx, dk = 0.
  |D_phi| <= a2 Wr rate + |a3| rate^2 + k4/Ixx rate^2;
  |h| <= c (|dr| + rate) + |ddr| + |D_phi| (3.10 corrected);
  dh = c (ddr - ddphi) + dddr - dD_phi, ddphi = u2/Ixx + D_phi (2.20), |u2| <= U_M, and
  dD_phi = -a2 Wr ddth - a3 (ddth dpsi + dth ddpsi) - k4/Ixx q'(dphi) ddphi, so with the
  acceleration bounds A_ch = U_M,ch / I_ch + |D_ch|:
  |dh| <= c (|ddr| + A_phi) + |dddr| + a2 Wr A_theta + |a3| rate (A_theta + A_psi) + 2 k4/Ixx rate A_phi.

``law = "equivalent"`` (k = k_eff = gu_plant/gu_model, h = h_eff = h_plant - k h_model):

* z: k = m_model/m_plant (cphi cth cancels), dk = 0. h_eff = (1 - k)(c (dr - dz) + ddr + g)
  + (k3p/mp - k k3m/mm) dz; dh_eff = (1 - k)(c (ddr - ddz) + dddr) + (k3p/mp - k k3m/mm) ddz
  with ddz = -k (v - h_model) - k3p/mp dz - g: |ddz| <= k (U_M + |h_model|) + k3p/mp dz + g.
* phi: k = Ixx_model/Ixx_plant, dk = 0. h_eff = (1 - k)(c (dr - dphi) + ddr) - (D_p - k D_m)
  where D_m uses Wr of the previous interval; ddphi = -k (v - h_model) + D_p (2.20 with the
  equivalent input), so A_phi = k (U_M + |h_model|) + |D_p|, and
  |dh_eff| <= |1 - k| (c (|ddr| + A_phi) + |dddr|) + (Jr_p + k Jr_m Ixx_p/Ixx_m) Wr A_theta / Ixx_p
  + |a3_p - k a3_m| rate (A_theta + A_psi) + 2 |k4_p/Ixx_p - k k4_m/Ixx_m| rate A_phi.
  With an exact model only the gyroscopic term survives, as in the a-posteriori evaluation.

U_M: the channel's ``u_max`` when finite, else the smallest admissible, |h/k|_max / q.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import numpy as np

from jaxquad import portable
from jaxquad.physics.params import Params
from jaxquad.physics.state import CHANNELS
from jaxquad.stability.a_posteriori import condition


@dataclass(frozen=True)
class Box:
    """The region of operation: angle [rad], rate [rad/s], dz [m/s], Wr [rad/s]; and the
    parameter range: every plant constant of :data:`RANGE_KEYS` within +/- param_spread
    (relative) of its value (:func:`a_priori_range`)."""

    angle: float = 0.25
    rate: float = 1.0
    dz: float = 2.0
    Wr: float = 50.0
    param_spread: float = 0.0


def reference_bounds(reference: str, ref=None) -> dict:
    """(|dr|, |ddr|, |dddr|) per channel for the named reference (SPEC 8)."""
    if reference == "attitude":
        a = (0.174, 0.174, 0.174)
        return {"z": (1.0, 0.0, 0.0), "phi": a, "theta": a, "psi": a}
    if reference in ("hover", "step"):
        return {ch: (0.0, 0.0, 0.0) for ch in CHANNELS}
    raise ValueError(
        f"a-priori bounds are derived for the attitude, hover and step references, "
        f"not {reference!r}"
    )


def _f(x):
    """``x`` as a float64 numpy array (any shape)."""
    return np.asarray(x, float)


#: Plant and model constants the bounds use.
_CONSTANTS = ("m", "Ixx", "Iyy", "Izz", "Jr", "k3", "k4", "k5", "k6", "g")
#: The inertia of each angular channel, and the two other angular channels.
_INERTIA = {"phi": "Ixx", "theta": "Iyy", "psi": "Izz"}
_OTHER = {"phi": ("theta", "psi"), "theta": ("phi", "psi"), "psi": ("theta", "phi")}


def _raw_bounds(params: Params, law: str, reference: str, box: Box, q: float) -> dict:
    """The bounds of the module docstring, per channel: dH (max |dh|), dK (max |dk|),
    HK (max |h/k|), K_m, K_M; elementwise over any array shape of the leaves."""
    p, m, g = params.plant, params.model, params.gains
    P = {k: _f(getattr(p, k)) for k in _CONSTANTS}
    M = {k: _f(getattr(m, k)) for k in _CONSTANTS}
    R = reference_bounds(reference)
    gains = {ch: getattr(g, ch) for ch in CHANNELS}
    c = {ch: _f(gains[ch].c) for ch in CHANNELS}
    Dp, coef_p = _drift_bound(P, box.rate, box.Wr)
    Dm, coef_m = _drift_bound(M, box.rate, box.Wr)
    if law in ("paper", "st-paper"):
        return _paper_bounds(P, c, R, Dp, coef_p, gains, box, q)
    return _equivalent_bounds(P, M, c, R, Dp, Dm, coef_p, coef_m, gains, box, q)


def _drift_bound(V: dict, rate: float, Wr: float) -> tuple[dict, dict]:
    """|D_ch| over the box and the coefficients (gyroscopic, Coriolis, aerodynamic) of the
    angular drifts, per angular channel, for the constants V (plant or model)."""
    a2, a3 = V["Jr"] / V["Ixx"], (V["Izz"] - V["Iyy"]) / V["Ixx"]
    a5, a6 = V["Jr"] / V["Iyy"], (V["Ixx"] - V["Izz"]) / V["Iyy"]
    a8 = (V["Iyy"] - V["Ixx"]) / V["Izz"]
    return (
        {
            "phi": a2 * Wr * rate + abs(a3) * rate**2 + V["k4"] / V["Ixx"] * rate**2,
            "theta": a5 * Wr * rate + abs(a6) * rate**2 + V["k5"] / V["Iyy"] * rate**2,
            "psi": abs(a8) * rate**2 + V["k6"] / V["Izz"] * rate**2,
        },
        {
            "phi": (a2, a3, V["k4"] / V["Ixx"]),
            "theta": (a5, a6, V["k5"] / V["Iyy"]),
            "psi": (0.0 * a8, a8, V["k6"] / V["Izz"]),
        },
    )


def _paper_bounds(P, c, R, Dp, coef_p, gains, box: Box, q: float) -> dict:
    """``law = "paper"``: k = |gu| and h of the plant (module docstring, first list)."""
    rate, ang, dzb, Wr = box.rate, box.angle, box.dz, box.Wr
    H, K_m, K_M, dK = {}, {}, {}, {}
    H["z"] = c["z"] * (R["z"][0] + dzb) + R["z"][1] + P["k3"] / P["m"] * dzb + P["g"]
    K_m["z"], K_M["z"] = portable.cos(ang) ** 2 / P["m"], 1.0 / P["m"]
    dK["z"] = 2 * portable.sin(ang) * rate / P["m"]
    for ch, I in _INERTIA.items():
        H[ch] = c[ch] * (R[ch][0] + rate) + R[ch][1] + Dp[ch]
        K_m[ch] = K_M[ch] = 1.0 / P[I]
        dK[ch] = 0.0 * P[I]
    U = _input_bounds(gains, H, K_m, q)
    # acceleration bounds (rad/s^2) given |v| <= U_M
    A = {ch: U[ch] / P[I] + Dp[ch] for ch, I in _INERTIA.items()}
    ddz = U["z"] / P["m"] + P["k3"] / P["m"] * dzb + P["g"]
    dH = {"z": c["z"] * R["z"][1] + R["z"][2] + abs(c["z"] - P["k3"] / P["m"]) * ddz}
    for ch in _INERTIA:
        o1, o2 = _OTHER[ch]
        gyro_p, cor_p, aero_p = coef_p[ch]
        if ch == "psi":  # D_psi = -a8 dth dphi - k6/Izz q(dpsi)
            d_drift = abs(cor_p) * rate * (A["theta"] + A["phi"]) + 2 * aero_p * rate * A["psi"]
        else:
            d_drift = (
                gyro_p * Wr * A[o1]
                + abs(cor_p) * rate * (A[o1] + A[o2])
                + 2 * aero_p * rate * A[ch]
            )
        dH[ch] = c[ch] * (R[ch][1] + A[ch]) + R[ch][2] + d_drift
    return _per_channel(H, K_m, K_M, dK, dH)


def _equivalent_bounds(P, M, c, R, Dp, Dm, coef_p, coef_m, gains, box: Box, q: float) -> dict:
    """``law = "equivalent"``: k = k_eff = gu_plant/gu_model, h = h_eff = h_plant - k h_model
    (module docstring, second list)."""
    rate, dzb, Wr = box.rate, box.dz, box.Wr
    H, K_m, K_M, dK, H_model = {}, {}, {}, {}, {}
    H_model["z"] = c["z"] * (R["z"][0] + dzb) + R["z"][1] + M["k3"] / M["m"] * dzb + M["g"]
    k = M["m"] / P["m"]
    K_m["z"] = K_M["z"] = k
    dK["z"] = 0.0 * k
    H["z"] = (
        abs(1 - k) * (c["z"] * (R["z"][0] + dzb) + R["z"][1] + P["g"])
        + abs(P["k3"] / P["m"] - k * M["k3"] / M["m"]) * dzb
    )
    for ch, I in _INERTIA.items():
        H_model[ch] = c[ch] * (R[ch][0] + rate) + R[ch][1] + Dm[ch]
        k = M[I] / P[I]
        K_m[ch] = K_M[ch] = k
        dK[ch] = 0.0 * k
        H[ch] = abs(1 - k) * (c[ch] * (R[ch][0] + rate) + R[ch][1]) + _drift_mismatch(
            ch, coef_p, coef_m, k, P, M, I, rate, Wr
        )
    U = _input_bounds(gains, H, K_m, q)
    # acceleration bounds (rad/s^2) given |v| <= U_M
    A = {ch: K_M[ch] * (U[ch] + H_model[ch]) + Dp[ch] for ch in _INERTIA}
    k = K_M["z"]
    ddz = k * (U["z"] + H_model["z"]) + P["k3"] / P["m"] * dzb + P["g"]
    dH = {
        "z": abs(1 - k) * (c["z"] * (R["z"][1] + ddz) + R["z"][2])
        + abs(P["k3"] / P["m"] - k * M["k3"] / M["m"]) * ddz
    }
    for ch in _INERTIA:
        o1, o2 = _OTHER[ch]
        gyro_p, cor_p, aero_p = coef_p[ch]
        gyro_m, cor_m, aero_m = coef_m[ch]
        k = K_M[ch]
        gyro = (gyro_p + k * gyro_m) * Wr * A[o1] if ch != "psi" else 0.0
        cor = abs(cor_p - k * cor_m) * rate * (A[o1] + A[o2])
        aero = 2 * abs(aero_p - k * aero_m) * rate * A[ch]
        dH[ch] = abs(1 - k) * (c[ch] * (R[ch][1] + A[ch]) + R[ch][2]) + gyro + cor + aero
    return _per_channel(H, K_m, K_M, dK, dH)


def _input_bounds(gains: dict, H: dict, K_m: dict, q: float) -> dict:
    """U_M per channel: the channel's ``u_max`` where finite, else the smallest admissible,
    |h/k|_max / q."""
    U = {}
    for ch in CHANNELS:
        u_max = _f(gains[ch].u_max)
        U[ch] = np.where(np.isfinite(u_max), u_max, H[ch] / K_m[ch] / q)
    return U


def _per_channel(H: dict, K_m: dict, K_M: dict, dK: dict, dH: dict) -> dict:
    """``{ch: {dH, dK, HK, K_m, K_M}}``, each broadcast to the common shape of the leaves."""
    return {
        ch: {
            "dH": dH[ch] + 0 * K_m[ch],
            "dK": dK[ch] + 0 * K_m[ch],
            "HK": H[ch] / K_m[ch],
            "K_m": K_m[ch] + 0 * H[ch],
            "K_M": K_M[ch] + 0 * H[ch],
        }
        for ch in CHANNELS
    }


def a_priori(
    params: Params, law: str, reference: str = "attitude", box: Box = Box(), q: float = 0.5
) -> dict:
    """Bounds and condition (3.4) per channel: ``{ch: {C, K_m, K_M, q, U_M, holds, ...}}``.

    Args:
        params: parameter tree; any leaf may be an (N,) array (vectorised over variants).
        law: ``"st-paper"`` or ``"st-equivalent"`` (or ``"paper"``, ``"equivalent"``); the
            equivalent law's bounds hold for every controller acting through the model's
            equivalent control with a super-twisting channel law. reference: the reference kind (its derivative
            bounds enter h and dh). box: the region of operation. q: used where U_M = inf.
    """
    raw = _raw_bounds(params, law, reference, box, q)
    out = {}
    for ch in CHANNELS:
        g = getattr(params.gains, ch)
        r = raw[ch]
        out[ch] = condition(
            max_dh=r["dH"],
            max_dk=r["dK"],
            max_h_over_k=r["HK"],
            K_m=r["K_m"],
            K_M=r["K_M"],
            lam=_f(g.lam),
            alpha=_f(g.alpha),
            u_max=_f(g.u_max),
            q=q,
        )
    return out


def _drift_mismatch(ch, coef_p, coef_m, k, P, M, I, rate, Wr):
    """Bound of |D_plant - k D_model| over the box (Wr and Wr_prev each within +/- Wr)."""
    gyro_p, cor_p, aero_p = coef_p[ch]
    gyro_m, cor_m, aero_m = coef_m[ch]
    gyro = (gyro_p + k * gyro_m) * Wr * rate if ch != "psi" else 0.0
    return gyro + abs(cor_p - k * cor_m) * rate**2 + abs(aero_p - k * aero_m) * rate**2


#: Plant constants a parameter range perturbs (the model stays as designed).
RANGE_KEYS = ("m", "Ixx", "Iyy", "Izz", "Jr", "k3", "k4", "k5", "k6")


def a_priori_range(
    params: Params,
    law: str,
    reference: str = "attitude",
    box: Box = Box(),
    q: float = 0.5,
    spread: float | None = None,
    keys=RANGE_KEYS,
) -> dict:
    """:func:`a_priori` over a parameter range: each plant constant in ``keys`` may lie
    anywhere in [1 - spread, 1 + spread] times its value (the model is not perturbed).

    The bounds are evaluated at the 2^d corners of that box and combined conservatively
    (C, K_M, |h/k| at their largest, K_m at its smallest), then (3.4) is evaluated on the
    combination. Every term of the derivation above is monotone in each constant on the box
    when no difference inside an absolute value changes sign there (c - k3/m, Izz - Iyy,
    Ixx - Izz, Iyy - Ixx, 1 - k_eff): true for Table II with spreads up to 30 %, where the
    corners give the exact extremes. ``spread = 0`` is :func:`a_priori`.
    """
    spread = box.param_spread if spread is None else spread
    if spread == 0:
        return a_priori(params, law, reference, box, q)
    import dataclasses
    import itertools

    corners = np.array(
        list(itertools.product((1 - spread, 1 + spread), repeat=len(keys)))
    )  # (K, d)
    plant = params.plant
    values = {
        k: np.asarray(getattr(plant, k), float)[..., None] * corners[:, i]
        for i, k in enumerate(keys)
    }
    expanded = dataclasses.replace(params, plant=dataclasses.replace(plant, **values))
    # gains and model broadcast against the corner axis
    expand = lambda tree: jax.tree.map(lambda v: np.asarray(v, float)[..., None], tree)  # noqa: E731
    expanded = dataclasses.replace(expanded, gains=expand(params.gains), model=expand(params.model))
    raw = _raw_bounds(expanded, law, reference, box, q)
    out = {}
    for ch in CHANNELS:
        r = raw[ch]
        g = getattr(params.gains, ch)
        out[ch] = condition(
            max_dh=r["dH"].max(-1),
            max_dk=r["dK"].max(-1),
            max_h_over_k=r["HK"].max(-1),
            K_m=r["K_m"].min(-1),
            K_M=r["K_M"].max(-1),
            lam=_f(g.lam),
            alpha=_f(g.alpha),
            u_max=_f(g.u_max),
            q=q,
        )
    return out
