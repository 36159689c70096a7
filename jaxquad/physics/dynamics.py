"""The plant: rigid-body quadrotor vector field (SPEC 2, eqs 2.17-2.22 corrected) and RK4.

One vehicle per call; ``vmap`` adds the batch. The signature is the control world's
``f(t, s, u, params)`` so a second integrator (scipy's ``solve_ivp``) can check it.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxquad._xla.fusion import once
from jaxquad._xla.trig import sincos
from jaxquad.physics.state import Input, State
from jaxquad.physics.vehicle import Model


def aero_drag(w, aero_moment: str):
    """Aerodynamic friction moment shape q(w) of eq 2.10.

    ``"signed"``: w*|w| (opposes motion; default). ``"paper"``: w^2 as printed.
    """
    return w * jnp.abs(w) if aero_moment == "signed" else w * w


def drift_torques(s: State, Wr, v: Model, aero_moment: str):
    """Body torques [N m] acting without the rotors' control torques (eqs 2.20-2.22 times I).

    Gyroscopic (Jr*Wr), Coriolis and aerodynamic-friction terms.

    Returns:
        (tau_phi, tau_theta, tau_psi), scalars.
    """
    tau_phi = (
        -v.Jr * Wr * s.dtheta
        - (v.Izz - v.Iyy) * s.dtheta * s.dpsi
        - v.k4 * aero_drag(s.dphi, aero_moment)
    )
    tau_theta = (
        v.Jr * Wr * s.dphi
        - (v.Ixx - v.Izz) * s.dphi * s.dpsi
        - v.k5 * aero_drag(s.dtheta, aero_moment)
    )
    tau_psi = -(v.Iyy - v.Ixx) * s.dtheta * s.dphi - v.k6 * aero_drag(s.dpsi, aero_moment)
    return tau_phi, tau_theta, tau_psi


def angular_drift(s: State, Wr, v: Model, aero_moment: str):
    """Angular accelerations [rad/s^2] with the control torques set to zero (eqs 2.20-2.22).

    The controller's ``h`` (SPEC 5) uses this expression with the model's constants.

    Returns:
        (drift_phi, drift_theta, drift_psi), scalars.
    """
    tau_phi, tau_theta, tau_psi = drift_torques(s, Wr, v, aero_moment)
    # products with reciprocals: see vector_field
    return tau_phi * (1.0 / v.Ixx), tau_theta * (1.0 / v.Iyy), tau_psi * (1.0 / v.Izz)


def vector_field(
    t, s: State, u: Input, p: Model, aero_moment: str = "signed", external=None
) -> State:
    """ds/dt of the quadrotor (SPEC 2).

    Args:
        t: time [s] (read only by ``external``; kept for the standard signature).
        s: state (12 scalar leaves).
        u: plant input: thrust u1 [N], torques u2..u4 [N m], residual rotor speed Wr [rad/s].
        p: the true vehicle's constants.
        aero_moment: ``"signed"`` or ``"paper"`` (static).
        external: optional function ``(t, s) -> Wrench`` of the environment
            (:mod:`jaxquad.environment`): world-frame forces [N] and body torques [N m] added
            to the plant, evaluated at t (static: None compiles the plant without them).

    Returns:
        The time derivative as a :class:`State` (d/dt of each component).
    """
    # each sine and cosine once per stage, not once per acceleration that reads it
    sphi, cphi = map(once, sincos(s.phi))
    sth, cth = map(once, sincos(s.theta))
    spsi, cpsi = map(once, sincos(s.psi))
    # Newton and Euler: sum of forces times 1/m, sum of torques times 1/I. The reciprocals are
    # of constants (one scalar division per call, or per variant when a sweep varies m or I):
    # a vector division costs about ten products on the CPU, and the step held 39 of them
    # (benchmarks/README.md, item 13). once() keeps each acceleration a buffer, so the RK4
    # stage that reads it does not recompute it (XLA's CPU fusion copies cheap producers
    # into every consumer).
    fx = (cphi * sth * cpsi + sphi * spsi) * u.u1 - p.k1 * s.dx  # (2.17)
    fy = (cphi * sth * spsi - sphi * cpsi) * u.u1 - p.k2 * s.dy  # (2.18) corrected
    fz = cphi * cth * u.u1 - p.k3 * s.dz  # (2.19)
    tau_phi, tau_theta, tau_psi = drift_torques(s, u.Wr, p, aero_moment)
    tau_phi, tau_theta, tau_psi = u.u2 + tau_phi, u.u3 + tau_theta, u.u4 + tau_psi  # (2.20-22)
    if external is not None:
        w = external(t, s)
        fx, fy, fz = fx + w.fx, fy + w.fy, fz + w.fz
        tau_phi, tau_theta, tau_psi = tau_phi + w.tx, tau_theta + w.ty, tau_psi + w.tz
    inv_m = 1.0 / p.m
    ddx, ddy, ddz = once(fx * inv_m), once(fy * inv_m), once(fz * inv_m - p.g)
    ddphi = once(tau_phi * (1.0 / p.Ixx))
    ddtheta = once(tau_theta * (1.0 / p.Iyy))
    ddpsi = once(tau_psi * (1.0 / p.Izz))
    return State(s.dx, s.dy, s.dz, s.dphi, s.dtheta, s.dpsi, ddx, ddy, ddz, ddphi, ddtheta, ddpsi)


def _axpy(a, x, y):
    """y + a*x, leaf by leaf."""
    return jax.tree.map(lambda xi, yi: yi + a * xi, x, y)


def rk4_step(f, t, s, u, p, dt, aero_moment: str = "signed", external=None):
    """One classic Runge-Kutta 4 step of ``ds/dt = f(t, s, u, p)`` with u held constant.

    Args:
        f: vector field with the signature of :func:`vector_field`.
        t: time at the start of the step [s]. s: state. u: input, held over the step.
        p: plant constants. dt: step [s]. external: the environment's wrench function
            (see :func:`vector_field`) or None.

    Returns:
        The state at t + dt.
    """
    half = 0.5 * dt
    k1 = f(t, s, u, p, aero_moment, external)
    k2 = f(t + half, _axpy(half, k1, s), u, p, aero_moment, external)
    k3 = f(t + half, _axpy(half, k2, s), u, p, aero_moment, external)
    k4 = f(t + dt, _axpy(dt, k3, s), u, p, aero_moment, external)
    sixth = dt / 6.0
    return jax.tree.map(
        lambda si, a, b, c, d: si + sixth * (a + 2.0 * (b + c) + d), s, k1, k2, k3, k4
    )
