"""Condition (3.4) for the super-twisting position loop (``Settings.outer = "st"``), a priori.

Along the loop of :mod:`jaxquad.references.outer_loop`, per horizontal axis, with
sigma = de + c_xy e and delta the acceleration the command misses (the vehicle's
ddp = a + delta)::

    d sigma = -lambda_xy |sigma|^(1/2) sign(sigma) + w,   dw = -alpha_xy sign(sigma) - d delta/dt

the form ``dsigma = h + k v`` of SPEC 10 with k = 1 (K_m = K_M = 1, dk = 0), h = -delta and
the integral term bounded by ``outer.i_max``. What delta holds, bounded here from the run's
parameters (:func:`bounds`):

* the wind's drag on the airspeed, k1_p/m_p (w - v), less the model's compensation of the
  ground speed, k1_m/m_m v: delta = k1_p/m_p w + (k1_m/m_m - k1_p/m_p) v, so
  |h| <= k1_p/m_p W + |k1_m/m_m - k1_p/m_p| V and
  |dh| <= k1_p/m_p W' + |k1_m/m_m - k1_p/m_p| A,
  with W the largest wind speed on the axis (mean plus gust amplitude), W' its largest rate
  (a 1-cosine gust of amplitude a and duration d: pi a / d), V the largest ground speed of
  the box and A = g tan(tilt_max) the largest horizontal acceleration the tilt limit allows.

Left out, and said so in the result: Dryden turbulence (Gaussian: no bound on its rate; a
run with ``wind.turbulence.w20`` > 0 gets ``holds`` False with C = inf), the aerodynamic
wrench of :mod:`jaxquad.physics.aerodynamics`, and the inner loops' tracking lag (the tilt
set-points are assumed realised): the condition is a statement about the outer loop alone,
as the inner loops' is about theirs.
"""

from __future__ import annotations

import math

import numpy as np

from jaxquad.stability.a_posteriori import condition

#: The largest ground speed [m/s] of the a-priori box (a hold or a path flown near it).
SPEED = 2.0


def _axis_wind(mean, gust) -> tuple[float, float]:
    """(largest |w|, largest |dw/dt|) on one world axis [m/s, m/s^2]."""
    amp, duration = abs(float(gust.amp)), float(gust.duration)
    rate = math.pi * amp / duration if amp > 0 else 0.0
    return abs(float(mean)) + amp, rate


def bounds(params, speed: float = SPEED) -> dict:
    """The a-priori bounds of h = -delta for the horizontal axes (module docstring).

    Returns:
        max_h [m/s^2], max_dh [m/s^3], the wind's largest speed and rate, and ``left_out``.
    """
    w = params.wind
    W, Wdot = map(max, zip(_axis_wind(w.mean.x, w.gust.x), _axis_wind(w.mean.y, w.gust.y)))
    p, m = params.plant, params.model
    drag = float(p.k1) / float(p.m)
    mismatch = abs(float(m.k1) / float(m.m) - drag)
    tilt = float(params.outer.tilt_max)
    accel = float(m.g) * math.tan(tilt)
    turbulent = float(w.turbulence.w20) > 0
    return {
        "max_h": drag * W + mismatch * speed,
        "max_dh": math.inf if turbulent else drag * Wdot + mismatch * accel,
        "wind": W,
        "wind_rate": Wdot,
        "left_out": "Dryden turbulence (unbounded rate)" if turbulent else "",
    }


def outer_condition(params, q: float = 0.5, speed: float = SPEED) -> dict:
    """(3.4) for the ``st`` outer loop's gains ``outer.lambda_xy``, ``outer.alpha_xy`` with
    the a-priori bounds of :func:`bounds` (k = 1; U_M = max|h| / q, the integral term's own
    bound ``outer.i_max`` being a clip, not Levant's saturation logic).

    Returns:
        a dict of floats: C, K_m, K_M, q, U_M, lambda_min, holds, lambda_margin,
        alpha_margin (as :func:`jaxquad.stability.a_posteriori.condition`), the bounds, and
        ``assumes``: what the bound leaves out.
    """
    b = bounds(params, speed)
    o = params.outer
    out = condition(b["max_dh"], 0.0, b["max_h"], 1.0, 1.0, float(o.lambda_xy),
                    float(o.alpha_xy), math.inf, q)  # fmt: skip
    out = {k: (bool(v) if k == "holds" else float(v)) for k, v in out.items()}
    if not np.isfinite(b["max_dh"]):
        out["holds"] = False
    left = [b["left_out"]] if b["left_out"] else []
    left += ["the aerodynamic wrench", "the inner loops' tracking lag"]
    return {**out, **{k: v for k, v in b.items() if k != "left_out"},
            "assumes": "leaves out " + ", ".join(left)}  # fmt: skip
