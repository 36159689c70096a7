"""Outer loop for position references: position error -> commanded acceleration -> angle
set-points for the inner super-twisting loops (SPEC 8), tilt-limited and command-filtered.

1. **Commanded acceleration** (PD on position, gains as leaves, feed-forward of the path's
   acceleration, and the model's drag compensated):
   a_i = dd{p_i}_ref + kp (p_i,ref - p_i) + kd (d{p_i}_ref - d{p_i}) + k_i/m d{p_i}, i = x, y, z.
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
   depends on the measured state.

The altitude channel keeps its own super-twisting loop on z_ref (SPEC 5); yaw follows
psi_d = 0 (``yaw = "constant"``) or the path's heading atan2(dy, dx) (``yaw = "path"``).
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp


class FilterState(NamedTuple):
    """Command-filter states of the two angle set-points [rad, rad/s]."""

    phi: float
    dphi: float
    theta: float
    dtheta: float


def commanded_acceleration(p, dp, ddp, s, outer, model):
    """(ax, ay, az) [m/s^2] for path p, dp, ddp (Path) and state s."""
    ax = ddp.x + outer.kp_xy * (p.x - s.x) + outer.kd_xy * (dp.x - s.dx) + model.k1 / model.m * s.dx
    ay = ddp.y + outer.kp_xy * (p.y - s.y) + outer.kd_xy * (dp.y - s.dy) + model.k2 / model.m * s.dy
    az = ddp.z + outer.kp_z * (p.z - s.z) + outer.kd_z * (dp.z - s.dz) + model.k3 / model.m * s.dz
    return ax, ay, az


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


def filter_acceleration(f: FilterState, phi_d, theta_d, wn, zeta):
    """Second derivatives of the filtered set-points (the filter's right-hand side)."""
    return (
        wn * wn * (phi_d - f.phi) - 2.0 * zeta * wn * f.dphi,
        wn * wn * (theta_d - f.theta) - 2.0 * zeta * wn * f.dtheta,
    )


def euler_step(f: FilterState, ddphi, ddtheta, dt) -> FilterState:
    """The command filter after dt, given its accelerations (:func:`filter_acceleration`)."""
    return FilterState(
        f.phi + dt * f.dphi, f.dphi + dt * ddphi, f.theta + dt * f.dtheta, f.dtheta + dt * ddtheta
    )
