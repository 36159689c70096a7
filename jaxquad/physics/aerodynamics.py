"""Aerodynamic wrench from the airspeed: RotorPy's lumped model (Folk et al. 2023).

S. Folk, J. Paulos, V. Kumar, "RotorPy: A Python-based Multirotor Simulator with
Aerodynamics for Education and Research", 2023 (arXiv:2306.04485); the equations and signs
are those of ``Multirotor.compute_body_wrench`` in ``rotorpy/vehicles/multirotor.py``. For
one vehicle, in body axes (z up, along the rotors' thrust), with v_a the body-frame velocity
of the vehicle relative to the air and Omega its body rates:

    D       = -|v_a| diag(c_Dx, c_Dy, c_Dz) v_a                 parasitic drag, at the CoM
    v_i     = v_a + Omega x r_i                                 airspeed of rotor i's hub
    H_i     = -w_i diag(k_d, k_d, k_z) v_i                      rotor drag (H-force), induced drag
    M_flap_i = -k_flap w_i (v_i x e3)                           blade flapping
    F_B = D + sum_i H_i,     M_B = sum_i (r_i x H_i + M_flap_i)

RotorPy's translational lift (k_h, a thrust change with the in-plane airspeed) is not
modelled (docs/realism.md, "Aerodynamics", lists what else is left out).

jaxquad's frames and conventions (docs/model.md):

* the rotation body -> world is z-y-x, R = Rz(psi) Ry(theta) Rx(phi) (its third column is
  the thrust direction of eqs 2.17-2.19), so v_a = R^T (v - v_wind) and the plant receives
  the world-frame force R F_B;
* the body rates are (p, q, r) = (dphi, dtheta, dpsi): the plant's rotational equations
  (2.20-2.22) identify the Euler rates with the body rates, and M_B adds to their torques;
* the rotors sit where the "+" mixer (SPEC 3) puts them, arm l = ``plant.l``, in the plane
  of the centre of mass: u2 = l (F4 - F2) = sum y_i F_i and u3 = l (F3 - F1) = -sum x_i F_i
  give r_1 = (l, 0, 0), r_2 = (0, -l, 0), r_3 = (-l, 0, 0), r_4 = (0, l, 0).

Written out per component (no stacked vectors: benchmarks/README.md, item 19). With
S = w1 + w2 + w3 + w4 and the rotor-speed-weighted hub airspeed A = sum_i w_i v_i:

    A_x = S u + r l (w2 - w4),  A_y = S v + r l (w1 - w3),  A_z = S w + l (q (w3 - w1) + p (w4 - w2))
    sum_i H_i = -(k_d A_x, k_d A_y, k_z A_z),   sum_i M_flap_i = k_flap (-A_y, A_x, 0)
    sum_i r_i x H_i = (-k_z l (w (w4 - w2) + p l (w2 + w4)),
                        k_z l (w (w1 - w3) - q l (w1 + w3)),
                       -k_d l (v (w1 - w3) + u (w2 - w4) + r l S))
"""

from __future__ import annotations

import jax.numpy as jnp

from jaxquad._xla.fusion import once
from jaxquad._xla.trig import sincos
from jaxquad.physics.aero_params import Aero
from jaxquad.physics.state import Rotors, State


def rotation(phi, theta, psi):
    """The z-y-x rotation body -> world, R = Rz(psi) Ry(theta) Rx(phi), as a tuple of rows of
    scalars: ``R[i][j]``, column j is body axis j in world coordinates."""
    # once: the plant's vector field reads the same sines and cosines, and XLA's
    # common-subexpression elimination then evaluates each once per RK4 stage
    sphi, cphi = map(once, sincos(phi))
    sth, cth = map(once, sincos(theta))
    spsi, cpsi = map(once, sincos(psi))
    # the third column written as the thrust direction of vector_field (eqs 2.17-2.19),
    # operand for operand, so that it is computed once for both
    return (
        (cpsi * cth, cpsi * sth * sphi - spsi * cphi, cphi * sth * cpsi + sphi * spsi),
        (spsi * cth, spsi * sth * sphi + cpsi * cphi, cphi * sth * spsi - sphi * cpsi),
        (-sth, cth * sphi, cphi * cth),
    )


def to_body(R, x, y, z):
    """R^T (x, y, z): world-frame components in body axes."""
    return tuple(R[0][j] * x + R[1][j] * y + R[2][j] * z for j in range(3))


def to_world(R, x, y, z):
    """R (x, y, z): body-frame components in world axes."""
    return tuple(row[0] * x + row[1] * y + row[2] * z for row in R)


def _norm(x, y, z):
    """|(x, y, z)| with derivative 0 (not NaN) at the origin, where a rollout at rest in
    still air starts: |v| v is differentiable there (its derivative is 0)."""
    n2 = x * x + y * y + z * z
    positive = n2 > 0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, n2, 1.0)), 0.0)


def body_wrench(va, rates, w: Rotors, l, a: Aero):
    """The aerodynamic force and moment in body axes (module docstring).

    Args:
        va: (u, v, w), the body-frame velocity of the vehicle relative to the air [m/s].
        rates: (p, q, r), body rates [rad/s].
        w: the rotor speeds [rad/s] (>= 0).
        l: arm length [m] (rotor hub to centre of mass).
        a: the coefficients (:class:`~jaxquad.physics.aero_params.Aero`).

    Returns:
        (Fx, Fy, Fz) [N] and (Mx, My, Mz) [N m], body axes; scalars.
    """
    u, v, wz = va
    p, q, r = rates
    S = w.w1 + w.w2 + w.w3 + w.w4
    d13, d24 = w.w1 - w.w3, w.w2 - w.w4
    # sum_i w_i (v_a + Omega x r_i), rotor i at r_i of the module docstring
    Ax = S * u + r * l * d24
    Ay = S * v + r * l * d13
    Az = S * wz + l * (q * -d13 - p * d24)
    n = _norm(u, v, wz)
    force = (
        -n * a.c_Dx * u - a.k_d * Ax,
        -n * a.c_Dy * v - a.k_d * Ay,
        -n * a.c_Dz * wz - a.k_z * Az,
    )
    moment = (
        # sum r_i x H_i: only the axial H_iz acts about x and y (the hubs lie in the CoM's
        # plane), only the in-plane H_ix, H_iy about z; then the flapping moments
        -a.k_z * l * (-wz * d24 + p * l * (w.w2 + w.w4)) - a.k_flap * Ay,
        a.k_z * l * (wz * d13 - q * l * (w.w1 + w.w3)) + a.k_flap * Ax,
        -a.k_d * l * (v * d13 + u * d24 + r * l * S),
    )
    return force, moment


def wrench(s: State, rotors: Rotors, air, l, a: Aero):
    """The aerodynamic wrench on the plant, in the frames the plant integrates.

    Args:
        s: the plant state (z-y-x angles, world velocity, rates taken as body rates).
        rotors: the rotor speeds realised over the step [rad/s].
        air: (x, y, z) velocity of the air in the world frame [m/s] (the wind's
            ``WindState.velocity``), or None for still air.
        l: arm length [m] (``plant.l``). a: the coefficients (``Params.aero``).

    Returns:
        ((fx, fy, fz) world-frame force [N], (tx, ty, tz) body torques [N m]): the fields of
        an environment's :class:`~jaxquad.environment.base.Wrench`.
    """
    R = rotation(s.phi, s.theta, s.psi)
    vx, vy, vz = s.dx, s.dy, s.dz
    if air is not None:
        vx, vy, vz = vx - air[0], vy - air[1], vz - air[2]
    force, moment = body_wrench(to_body(R, vx, vy, vz), (s.dphi, s.dtheta, s.dpsi), rotors, l, a)
    return to_world(R, *force), moment
