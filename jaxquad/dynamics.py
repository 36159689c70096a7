"""The plant: rigid-body quadrotor vector field (SPEC 2, eqs 2.17-2.22 corrected) and RK4.

One vehicle per call; ``vmap`` adds the batch. The signature is the control world's
``f(t, s, u, params)`` so a second integrator (scipy's ``solve_ivp``) can check it.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .params import Model
from .state import Input, State


def aero_drag(w, aero_moment: str):
    """Aerodynamic friction moment shape q(w) of eq 2.10.

    ``"signed"``: w*|w| (opposes motion; default). ``"paper"``: w^2 as printed.
    """
    return w * jnp.abs(w) if aero_moment == "signed" else w * w


def angular_drift(s: State, Wr, v: Model, aero_moment: str):
    """Angular accelerations [rad/s^2] with the torques set to zero (eqs 2.20-2.22).

    Gyroscopic (Jr*Wr), Coriolis and aerodynamic-friction terms; the controller's ``h``
    (SPEC 5) uses the same expression with the model's constants.

    Returns:
        (drift_phi, drift_theta, drift_psi), scalars.
    """
    drift_phi = (-v.Jr * Wr / v.Ixx * s.dtheta - (v.Izz - v.Iyy) / v.Ixx * s.dtheta * s.dpsi
                 - v.k4 / v.Ixx * aero_drag(s.dphi, aero_moment))
    drift_theta = (v.Jr * Wr / v.Iyy * s.dphi - (v.Ixx - v.Izz) / v.Iyy * s.dphi * s.dpsi
                   - v.k5 / v.Iyy * aero_drag(s.dtheta, aero_moment))
    drift_psi = (-(v.Iyy - v.Ixx) / v.Izz * s.dtheta * s.dphi
                 - v.k6 / v.Izz * aero_drag(s.dpsi, aero_moment))
    return drift_phi, drift_theta, drift_psi


def wave(w, t):
    """Value of a :class:`~jaxquad.params.Wave` at time t [s]."""
    return w.const + w.amp * jnp.sin(2.0 * jnp.pi * w.freq * t + w.phase)


def vector_field(t, s: State, u: Input, p: Model, aero_moment: str = "signed",
                 disturbance=None) -> State:
    """ds/dt of the quadrotor (SPEC 2).

    Args:
        t: time [s] (unused by the nominal plant; kept for the standard signature).
        s: state (12 scalar leaves).
        u: plant input: thrust u1 [N], torques u2..u4 [N m], residual rotor speed Wr [rad/s].
        p: the true vehicle's constants.
        aero_moment: ``"signed"`` or ``"paper"`` (static).
        disturbance: optional :class:`~jaxquad.params.Disturbance`: world-frame forces [N]
            and body torques [N m] added to the plant, evaluated at t.

    Returns:
        The time derivative as a :class:`State` (d/dt of each component).
    """
    sphi, cphi = jnp.sin(s.phi), jnp.cos(s.phi)
    sth, cth = jnp.sin(s.theta), jnp.cos(s.theta)
    spsi, cpsi = jnp.sin(s.psi), jnp.cos(s.psi)
    thrust = u.u1 / p.m
    ddx = (cphi * sth * cpsi + sphi * spsi) * thrust - p.k1 / p.m * s.dx       # (2.17)
    ddy = (cphi * sth * spsi - sphi * cpsi) * thrust - p.k2 / p.m * s.dy       # (2.18) corrected
    ddz = cphi * cth * thrust - p.k3 / p.m * s.dz - p.g                        # (2.19)
    drift_phi, drift_theta, drift_psi = angular_drift(s, u.Wr, p, aero_moment)
    ddphi = u.u2 / p.Ixx + drift_phi                                           # (2.20)
    ddtheta = u.u3 / p.Iyy + drift_theta                                       # (2.21)
    ddpsi = u.u4 / p.Izz + drift_psi                                           # (2.22)
    if disturbance is not None:
        d = disturbance
        ddx, ddy, ddz = (ddx + wave(d.fx, t) / p.m, ddy + wave(d.fy, t) / p.m,
                         ddz + wave(d.fz, t) / p.m)
        ddphi, ddtheta, ddpsi = (ddphi + wave(d.tx, t) / p.Ixx, ddtheta + wave(d.ty, t) / p.Iyy,
                                 ddpsi + wave(d.tz, t) / p.Izz)
    return State(s.dx, s.dy, s.dz, s.dphi, s.dtheta, s.dpsi,
                 ddx, ddy, ddz, ddphi, ddtheta, ddpsi)


def _axpy(a, x, y):
    """y + a*x, leaf by leaf."""
    return jax.tree.map(lambda xi, yi: yi + a * xi, x, y)


def rk4_step(f, t, s, u, p, dt, aero_moment: str = "signed", disturbance=None):
    """One classic Runge-Kutta 4 step of ``ds/dt = f(t, s, u, p)`` with u held constant.

    Args:
        f: vector field with the signature of :func:`vector_field`.
        t: time at the start of the step [s]. s: state. u: input, held over the step.
        p: plant constants. dt: step [s].

    Returns:
        The state at t + dt.
    """
    half = 0.5 * dt
    k1 = f(t, s, u, p, aero_moment, disturbance)
    k2 = f(t + half, _axpy(half, k1, s), u, p, aero_moment, disturbance)
    k3 = f(t + half, _axpy(half, k2, s), u, p, aero_moment, disturbance)
    k4 = f(t + dt, _axpy(dt, k3, s), u, p, aero_moment, disturbance)
    sixth = dt / 6.0
    return jax.tree.map(lambda si, a, b, c, d: si + sixth * (a + 2.0 * (b + c) + d),
                        s, k1, k2, k3, k4)
