"""Dryden turbulence (MIL-F-8785C, low-altitude form) as exactly discretised shaping filters.

Scales and intensities at altitude h (in ft, 10 <= h <= 1000) from the wind speed at 20 ft,
W20 (MIL-F-8785C, 3.7.3.4; MIL-HDBK-1797):

    L_w = h,   L_u = L_v = h / (0.177 + 0.000823 h)^1.2            [ft]
    sigma_w = 0.1 W20,   sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4

Frozen field (Taylor's hypothesis): the spatial field is carried past the vehicle at the
speed V = max(|mean wind|, v_min), so a spatial frequency Omega is the temporal frequency
omega = Omega V. The one-sided spectra in rad/s (sigma^2 = integral over omega of Phi):

    Phi_u(omega) = sigma_u^2 (2 L_u / (pi V)) / (1 + (L_u omega / V)^2)
    Phi_v(omega) = sigma_v^2 (L_v / (pi V)) (1 + 3 (L_v omega / V)^2) / (1 + (L_v omega / V)^2)^2

(Phi_w as Phi_v with L_w, sigma_w). u is along the mean wind's horizontal direction (x when
there is none), v across it, w vertical.

Shaping filters, each driven by unit white noise and discretised *exactly* over the sample
time h (no Euler error, whatever h tau): the longitudinal one is the first-order Gauss-Markov
process x' = a x + sigma sqrt(1 - a^2) n, a = exp(-h/tau), tau = L/V. The transverse one is
K (1 + sqrt(3) tau s) / (1 + tau s)^2 = K (sqrt(3)/(1 + tau s) + (1 - sqrt(3))/(1 + tau s)^2)
with K = sigma sqrt(tau): two first-order lags in cascade, x1 = n/(1 + tau s),
x2 = x1/(1 + tau s), whose transition over h and whose noise covariance (Van Loan's integral)
have closed forms. Their initial state is drawn from the stationary distribution, so the
process is stationary from t = 0.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

FT = 0.3048  # m per ft
SQRT3 = 3.0**0.5


def scales(altitude_m, w20):
    """Length scales [m] and intensities [m/s] of the low-altitude Dryden model.

    Returns:
        (L_u, L_v, L_w, sigma_u, sigma_v, sigma_w).
    """
    h = altitude_m / FT
    shape = 0.177 + 0.000823 * h
    L_uv = h / shape**1.2 * FT
    sigma_w = 0.1 * w20
    sigma_uv = sigma_w / shape**0.4
    return L_uv, L_uv, h * FT, sigma_uv, sigma_uv, sigma_w


def psd_longitudinal(omega, sigma, L, V):
    """One-sided Dryden spectrum of u [(m/s)^2 / (rad/s)] at omega [rad/s]."""
    x = L * omega / V
    return sigma**2 * (2.0 * L / (jnp.pi * V)) / (1.0 + x * x)


def psd_transverse(omega, sigma, L, V):
    """One-sided Dryden spectrum of v or w [(m/s)^2 / (rad/s)] at omega [rad/s]."""
    x = L * omega / V
    return sigma**2 * (L / (jnp.pi * V)) * (1.0 + 3.0 * x * x) / (1.0 + x * x) ** 2


def _tail(x, n: int, terms: int = 10):
    """1 - exp(-x) sum_{k<n} x^k/k! = exp(-x) sum_{k>=n} x^k/k! (a Poisson tail), without the
    cancellation of the left side for small x: the series below x = 1, the closed form
    above (where it loses nothing)."""
    small = jnp.minimum(x, 1.0)
    term = small**n / jnp.exp(jax.lax.lgamma(jnp.asarray(n + 1.0, x.dtype)))
    series = term
    for k in range(n + 1, n + terms):
        term = term * small / k
        series = series + term
    series = jnp.exp(-small) * series
    head, term = jnp.ones_like(x), jnp.ones_like(x)
    for k in range(1, n):
        term = term * x / k
        head = head + term
    closed = 1.0 - jnp.exp(-x) * head
    return jnp.where(x < 1.0, series, closed)


class Filter(NamedTuple):
    """Per-sample coefficients of the three shaping filters (constants of a run).

    The transverse filters' states are kept scaled by K = sigma sqrt(tau) (so in m/s):
    y1' = a y1 + l11 n1, y2' = a (y2 + c y1) + l21 n1 + l22 n2, v = sqrt(3) y1 + (1 - sqrt(3)) y2.

    Attributes:
        a_u, b_u, s_u: u' = a_u u + b_u n; s_u = sigma_u.
        a_v, c_v, l11_v, l21_v, l22_v, s_v: the filter of v (s_v = sigma_v); ``*_w`` of w.
        cos_h, sin_h: direction of the mean wind in the horizontal plane (u's axis).
    """

    a_u: Any
    b_u: Any
    s_u: Any
    a_v: Any
    c_v: Any
    l11_v: Any
    l21_v: Any
    l22_v: Any
    s_v: Any
    a_w: Any
    c_w: Any
    l11_w: Any
    l21_w: Any
    l22_w: Any
    s_w: Any
    cos_h: Any
    sin_h: Any


def _transverse(sigma, L, V, h):
    """(a, c, l11, l21, l22, sigma) of the transverse filter over a sample time h [s].

    With r = h/tau: the transition of (x1, x2) is exp(-r) [[1, 0], [r, 1]]; the covariance of
    the noise it collects over h (unit white noise into x1' = (n - x1)/tau) is
    (1/tau) [[t1/2, t2/4], [t2/4, t3/4]] with the Poisson tails t_n = :func:`_tail` (2r, n);
    l.. is its Cholesky factor, times K = sigma sqrt(tau) (the states' scale)."""
    tau = L / V
    r = h / tau
    q11 = _tail(2.0 * r, 1) * 0.5
    q12 = _tail(2.0 * r, 2) * 0.25
    q22 = _tail(2.0 * r, 3) * 0.25
    l11 = jnp.sqrt(q11)
    l21 = q12 / l11
    l22 = jnp.sqrt(jnp.maximum(q22 - l21 * l21, 0.0))
    # K^2 / tau = sigma^2: the 1/tau of the covariance cancels against the scale
    return jnp.exp(-r), r, sigma * l11, sigma * l21, sigma * l22, sigma


def make_filter(turbulence, mean, h) -> Filter:
    """The filters' coefficients for a sample time h [s] (``Params.wind.turbulence``,
    ``Params.wind.mean``)."""
    L_u, L_v, L_w, s_u, s_v, s_w = scales(turbulence.altitude, turbulence.w20)
    speed2 = mean.x * mean.x + mean.y * mean.y + mean.z * mean.z
    # max(|mean|, v_min) through squares: the norm's derivative at still air would be NaN
    V = jnp.sqrt(jnp.maximum(speed2, turbulence.v_min * turbulence.v_min))
    r_u = h * V / L_u
    horizontal2 = mean.x * mean.x + mean.y * mean.y
    windy = horizontal2 > 0
    norm = jnp.sqrt(jnp.where(windy, horizontal2, 1.0))
    return Filter(
        jnp.exp(-r_u),
        s_u * jnp.sqrt(_tail(2.0 * r_u, 1)),  # sigma sqrt(1 - a^2), exact for small r
        s_u,
        *_transverse(s_v, L_v, V, h),
        *_transverse(s_w, L_w, V, h),
        cos_h=jnp.where(windy, mean.x / norm, 1.0),
        sin_h=jnp.where(windy, mean.y / norm, 0.0),
    )


class Gusts(NamedTuple):
    """The filters' states [m/s]: u, and (y1, y2) of v and of w."""

    u: Any
    v1: Any
    v2: Any
    w1: Any
    w2: Any


def stationary_state(f: Filter, n) -> Gusts:
    """The filters' state drawn from their stationary distribution (n: five unit normal
    draws): u ~ N(0, sigma_u^2); (y1, y2) with covariance sigma^2 [[2, 1], [1, 1]] / 4, the
    limit of the noise covariance of :func:`_transverse` (tails -> 1)."""
    half_root2 = 0.5 * 2.0**0.5

    def pair(sigma, n1, n2):
        # Cholesky factor of [[2, 1], [1, 1]] / 4: [[1/sqrt(2), 0], [1/(2 sqrt 2), 1/(2 sqrt 2)]]
        return sigma * half_root2 * n1, sigma * 0.5 * half_root2 * (n1 + n2)

    v1, v2 = pair(f.s_v, n[1], n[2])
    w1, w2 = pair(f.s_w, n[3], n[4])
    return Gusts(f.s_u * n[0], v1, v2, w1, w2)


def advance(g: Gusts, f: Filter, n) -> Gusts:
    """The filters' states one sample later; n: five unit normal draws."""
    return Gusts(
        u=f.a_u * g.u + f.b_u * n[0],
        v1=f.a_v * g.v1 + f.l11_v * n[1],
        v2=f.a_v * (g.v2 + f.c_v * g.v1) + f.l21_v * n[1] + f.l22_v * n[2],
        w1=f.a_w * g.w1 + f.l11_w * n[3],
        w2=f.a_w * (g.w2 + f.c_w * g.w1) + f.l21_w * n[3] + f.l22_w * n[4],
    )


def velocity(g: Gusts, f: Filter):
    """The turbulence velocity [m/s] in the world frame (x, y, z)."""
    u = g.u
    v = SQRT3 * g.v1 + (1.0 - SQRT3) * g.v2
    w = SQRT3 * g.w1 + (1.0 - SQRT3) * g.w2
    return f.cos_h * u - f.sin_h * v, f.sin_h * u + f.cos_h * v, w
