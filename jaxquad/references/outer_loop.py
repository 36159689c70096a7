"""Outer loop for position references: position error -> commanded acceleration -> angle
set-points for the inner super-twisting loops (SPEC 8), tilt-limited and command-filtered.

1. **Commanded acceleration** per horizontal axis i = x, y, with e = p_i,ref - p_i and
   de = d{p_i}_ref - d{p_i}, the path's acceleration fed forward and the model's drag
   compensated (+ k_i/m d{p_i}); the loop is ``Settings.outer`` (:data:`OUTER_LOOPS`):

   * ``pd``:  a_i = dd{p_i}_ref + kp e + kd de.
   * ``pid``: a_i = dd{p_i}_ref + kp e + kd de + ki I_i, dI_i/dt = e.
   * ``st``:  a super-twisting loop in the paper's form (eq 3.3 on the sliding variable
     sigma = de + c e of a double integrator): a_i = dd{p_i}_ref + c de
     + lambda |sigma|^(1/2) sign(sigma) + alpha I_i, dI_i/dt = sign(sigma).
     Along the loop d sigma = -lambda |sigma|^(1/2) sign(sigma) + w, dw = -alpha sign(sigma)
     - d{delta}, with delta the acceleration the command misses (wind, drag mismatch, the
     inner loop's lag): condition (3.4) with k = 1 (:func:`jaxquad.stability.outer.condition`).

   Altitude is PD in every loop (a_z = dd{z}_ref + kp_z e_z + kd_z de_z + k3/m dz): it only
   sets the thrust direction; the z channel's own super-twisting loop tracks z_ref (SPEC 5)
   and rejects a steady vertical force by its own integral term.

   **Anti-windup** of the integral loops: I_i is held while the tilt limit clips a
   set-point and while the thrust the command needs exceeds what the rotors give
   (m sqrt(ax^2 + ay^2 + (az + g)^2) > 4 b w_max^2, the model's b and the plant's w_max;
   compiled only where a w_max is finite, ``Settings.rotor_limit``), and I_i is clamped to
   +/- i_max / k (k = ki or alpha), so the integral term never commands more than
   ``outer.i_max`` [m/s^2]: at its bound it stops while the integrand pushes out and moves
   back at once when the integrand turns.
2. **Inversion** of eqs 2.17-2.19 without drag (the drag is in a already), for yaw psi_d:
   theta_d = atan((ax cpsi + ay spsi) / (az + g)),
   phi_d = atan(cos(theta_d) (ax spsi - ay cpsi) / (az + g)),
   thrust per mass = sqrt(ax^2 + ay^2 + (az + g)^2). :func:`forward` maps set-points back to
   the acceleration they produce (the round trip of the tests).
3. **Tilt limit**: phi_d, theta_d are clipped to +/- ``tilt_max``; a run whose set-points hit
   the limit is flagged (``tilt_limited``, with the time spent there), never silently flown.
4. **Command filter** (documented differentiator): each angle set-point drives a critically
   damped second-order filter, dd{r_f} = wn^2 (r_d - r_f) - 2 zeta wn d{r_f}, advanced by
   explicit Euler at the controller rate; (r_f, d{r_f}, dd{r_f}) are the reference, rate and
   acceleration the inner loop's sliding variable and equivalent control need (SPEC 5). The
   filter replaces the derivatives the inner loops would otherwise take of a signal that
   depends on the measured state. The integrals I_x, I_y advance by explicit Euler too.

The steady state in a constant horizontal force per mass delta (a wind's drag): ``pd`` stops
where kp e = -delta, an offset e = -delta/kp [m]; ``pid`` and ``st`` at e = 0, their integral
term equal to -delta (while |delta| < i_max). tests/test_outer_loops.py checks both against
the closed form.

Yaw follows psi_d = 0 (``yaw = "constant"``) or the path's heading atan2(dy, dx)
(``yaw = "path"``).
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from jaxquad.control.super_twisting import signed_sqrt

#: The outer loops by name (``Settings.outer``), and the outer gains each reads.
OUTER_LOOPS = {
    "pd": ("kp_xy", "kd_xy"),
    "pid": ("kp_xy", "kd_xy", "ki_xy", "i_max"),
    "st": ("lambda_xy", "alpha_xy", "c_xy", "i_max"),
}
#: The outer gains every loop reads (altitude, tilt limit, command filter).
COMMON_GAINS = ("kp_z", "kd_z", "tilt_max", "wn", "zeta")


class OuterState(NamedTuple):
    """What the outer loop carries: the command filter of the two angle set-points
    [rad, rad/s] and the integrals of the horizontal loop (``pid``: of the position error
    [m s]; ``st``: of sign(sigma) [s]; ``pd``: unused, zero)."""

    phi: float
    dphi: float
    theta: float
    dtheta: float
    ix: float
    iy: float


def _horizontal(law: str, e, de, dd_ref, integral, outer):
    """One horizontal axis: the commanded acceleration without the drag compensation
    [m/s^2] and the integrand of its integral state (0 for ``pd``)."""
    if law == "pd":
        return dd_ref + outer.kp_xy * e + outer.kd_xy * de, jnp.zeros_like(e)
    if law == "pid":
        return dd_ref + outer.kp_xy * e + outer.kd_xy * de + outer.ki_xy * integral, e
    sigma = de + outer.c_xy * e
    a = dd_ref + outer.c_xy * de + outer.lambda_xy * signed_sqrt(sigma) + outer.alpha_xy * integral
    return a, jnp.sign(sigma)


def commanded_acceleration(law: str, p, dp, ddp, s, z: OuterState, outer, model):
    """(ax, ay, az) [m/s^2] for path p, dp, ddp (Path), state s and outer state z, with
    the integrands (d I_x/dt, d I_y/dt) before anti-windup."""
    ax, rx = _horizontal(law, p.x - s.x, dp.x - s.dx, ddp.x, z.ix, outer)
    ay, ry = _horizontal(law, p.y - s.y, dp.y - s.dy, ddp.y, z.iy, outer)
    ax = ax + model.k1 / model.m * s.dx
    ay = ay + model.k2 / model.m * s.dy
    az = ddp.z + outer.kp_z * (p.z - s.z) + outer.kd_z * (dp.z - s.dz) + model.k3 / model.m * s.dz
    return (ax, ay, az), (rx, ry)


def held_integrands(integrands, saturated):
    """Each integrand, zero while the tilt or thrust limit is active (``saturated``)."""
    return tuple(jnp.where(saturated, 0.0, r) for r in integrands)


def integral_bound(law: str, outer):
    """The clamp of the integral states, i_max / k (k = ki_xy or alpha_xy; inf for k = 0),
    or None for ``pd`` (no integral)."""
    if law == "pd":
        return None
    return outer.i_max / (outer.ki_xy if law == "pid" else outer.alpha_xy)


def thrust_limited(ax, ay, az, model, plant):
    """Whether the thrust the command (ax, ay, az) needs, m sqrt(ax^2 + ay^2 + (az + g)^2)
    [N], exceeds the rotors' 4 b w_max^2 (never with w_max = inf); compared squared, so no
    square root is taken in the step."""
    up = jnp.maximum(az + model.g, 1e-3)  # as the inversion keeps a free fall upright
    need = model.m * model.m * (ax * ax + ay * ay + up * up)
    most = 4.0 * model.b * plant.w_max * plant.w_max
    return need > most * most


def inversion(ax, ay, az, psi, g):
    """Angle set-points and thrust per mass [m/s^2] that produce (ax, ay, az) at yaw psi."""
    cpsi, spsi = jnp.cos(psi), jnp.sin(psi)
    up = jnp.maximum(az + g, 1e-3)  # a free-fall command cannot be inverted: keep it upright
    theta = jnp.arctan((ax * cpsi + ay * spsi) / up)
    phi = jnp.arctan(jnp.cos(theta) * (ax * spsi - ay * cpsi) / up)
    return phi, theta, jnp.sqrt(ax * ax + ay * ay + up * up)


def forward(phi, theta, psi, thrust, g):
    """Accelerations of eqs 2.17-2.19 without drag for thrust per mass ``thrust``."""
    cph, sph, cth, sth = jnp.cos(phi), jnp.sin(phi), jnp.cos(theta), jnp.sin(theta)
    cps, sps = jnp.cos(psi), jnp.sin(psi)
    return (
        (cph * sth * cps + sph * sps) * thrust,
        (cph * sth * sps - sph * cps) * thrust,
        cph * cth * thrust - g,
    )


def filter_acceleration(f: OuterState, phi_d, theta_d, wn, zeta):
    """Second derivatives of the filtered set-points (the filter's right-hand side)."""
    return (
        wn * wn * (phi_d - f.phi) - 2.0 * zeta * wn * f.dphi,
        wn * wn * (theta_d - f.theta) - 2.0 * zeta * wn * f.dtheta,
    )


def euler_step(f: OuterState, ddphi, ddtheta, rates, dt, bound=None) -> OuterState:
    """The outer state after dt, given the filter's accelerations (:func:`filter_acceleration`),
    the integrands ``rates`` = (d I_x/dt, d I_y/dt) after anti-windup and the integrals'
    clamp ``bound`` (:func:`integral_bound`; None: no integral)."""
    ix, iy = f.ix + dt * rates[0], f.iy + dt * rates[1]
    if bound is not None:
        ix, iy = jnp.clip(ix, -bound, bound), jnp.clip(iy, -bound, bound)
    return OuterState(
        f.phi + dt * f.dphi,
        f.dphi + dt * ddphi,
        f.theta + dt * f.dtheta,
        f.dtheta + dt * ddtheta,
        ix,
        iy,
    )
