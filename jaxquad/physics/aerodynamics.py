"""Aerodynamic wrench from the airspeed: RotorPy's lumped model (Folk et al. 2023).

S. Folk, J. Paulos, V. Kumar, "RotorPy: A Python-based Multirotor Simulator with
Aerodynamics for Education and Research", 2023 (arXiv:2306.04485); the equations and signs
are those of ``Multirotor.compute_body_wrench`` in ``rotorpy/vehicles/multirotor.py``
(spencerfolk/rotorpy, commit 0375b1e59fc6, the version with translational lift). For one
vehicle, in body axes (z up, along the rotors' thrust), with v_a the body-frame velocity
of the vehicle relative to the air and Omega its body rates:

    D        = -|v_a| diag(c_Dx, c_Dy, c_Dz) v_a                parasitic drag, at the CoM
    v_i      = v_a + Omega x r_i                                airspeed of rotor i's hub
    H_i      = -w_i diag(k_d, k_d, k_z) v_i                     rotor drag (H-force), induced drag
    L_i      = k_h (v_ix^2 + v_iy^2) e3                         translational lift
    M_flap_i = -k_flap w_i (v_i x e3)                           blade flapping
    F_B = D + sum_i (H_i + L_i),     M_B = sum_i (r_i x (H_i + L_i) + M_flap_i)

(the rotors' own thrust b w_i^2 and its moments are the mixer's,
:func:`jaxquad.physics.mixer.realised_input`; RotorPy adds them in the same function).

jaxquad's frames and conventions (docs/model.md):

* the rotation body -> world is z-y-x, R = Rz(psi) Ry(theta) Rx(phi) (its third column is
  the thrust direction of eqs 2.17-2.19), so v_a = R^T (v - v_wind) and the plant receives
  the world-frame force R F_B;
* the body rates are (p, q, r) = (dphi, dtheta, dpsi): the plant's rotational equations
  (2.20-2.22) identify the Euler rates with the body rates, and M_B adds to their torques;
* the rotors sit where the plant's frame puts them (:func:`jaxquad.physics.frame.
  rotor_positions`), arm l = ``plant.l``, in the plane of the centre of mass:
  r_1 = (c, e), r_2 = (e, -c), r_3 = (-c, -e), r_4 = (-e, c), with c = l, e = 0 ("+") or
  c = e = l / sqrt 2 ("x", RotorPy's ``rotor_pos``).

Written out per component (no stacked vectors: benchmarks/README.md, item 19), through the
rotor-speed-weighted moments of the hub positions, with d13 = w1 - w3, d24 = w2 - w4,
s13 = w1 + w3, s24 = w2 + w4, S = s13 + s24 and l^2 = c^2 + e^2 (every hub's):

    Sx = sum w_i x_i = c d13 + e d24,       Sy = sum w_i y_i = e d13 - c d24
    Sxx = c^2 s13 + e^2 s24,  Syy = e^2 s13 + c^2 s24,  Sxy = sum w_i x_i y_i = c e (s13 - s24)
    A = sum_i w_i v_i = (S u - r Sy,  S v + r Sx,  S w + p Sy - q Sx)
    sum_i H_i = -(k_d A_x, k_d A_y, k_z A_z),   sum_i M_flap_i = k_flap (-A_y, A_x, 0)
    sum_i r_i x H_i = (-k_z (w Sy + p Syy - q Sxy),  k_z (w Sx + p Sxy - q Sxx),
                       -k_d (v Sx - u Sy + r l^2 S))
    sum_i L_i = 4 k_h (u^2 + v^2 + r^2 l^2) e3,   sum_i r_i x L_i = -4 k_h l^2 r (u, v, 0)

(the lift's sums use sum x_i = sum y_i = sum x_i y_i = 0 and sum x_i^2 = sum y_i^2 = 2 l^2,
true of both frames: translational lift makes a moment only with a yaw rate). The moments
of the rotor speeds (:func:`hub_moments`) hold over a plant step, so the plant computes
them once per step and :func:`wrench` reads them at every RK4 stage.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax.numpy as jnp

from jaxquad._xla.fusion import once
from jaxquad._xla.trig import sincos
from jaxquad.physics.aero_params import Aero
from jaxquad.physics.frame import rotor_positions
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


def _norm(xy2, z):
    """|(x, y, z)| from xy2 = x^2 + y^2 (which the lift reads too) and z, with derivative 0
    (not NaN) at the origin, where a rollout at rest in still air starts: |v| v is
    differentiable there (its derivative is 0)."""
    n2 = xy2 + z * z
    positive = n2 > 0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, n2, 1.0)), 0.0)


class HubMoments(NamedTuple):
    """The rotor-speed-weighted moments of the hubs' positions (module docstring), for one
    plant step: they depend on the rotor speeds, held over the step, and the frame, not on
    the state, so every RK4 stage reads the same (:func:`hub_moments`).

    Attributes:
        S: sum w_i [rad/s]. Sx, Sy: sum w_i x_i, sum w_i y_i [m rad/s]. Sxx, Syy, Sxy: sum
        w_i x_i^2, sum w_i y_i^2, sum w_i x_i y_i [m^2 rad/s]. l2: every hub's squared
        distance from the centre, c^2 + e^2 [m^2].
    """

    S: Any
    Sx: Any
    Sy: Any
    Sxx: Any
    Syy: Any
    Sxy: Any
    l2: Any


def hub_moments(w: Rotors, frame, l) -> HubMoments:
    """:class:`HubMoments` of rotor speeds w [rad/s] with the hubs of layout ``frame`` (0 "+",
    1 "x") at arm ``l`` [m] (:func:`~jaxquad.physics.frame.rotor_positions`: rotor 1 at
    (c, e), the others by the layouts' quarter-turn symmetry)."""
    c, e = rotor_positions(frame, l)[0]
    s13, s24 = w.w1 + w.w3, w.w2 + w.w4
    d13, d24 = w.w1 - w.w3, w.w2 - w.w4
    cc, ee = c * c, e * e
    return HubMoments(
        S=s13 + s24,
        Sx=c * d13 + e * d24,
        Sy=e * d13 - c * d24,
        Sxx=cc * s13 + ee * s24,
        Syy=ee * s13 + cc * s24,
        Sxy=c * e * (s13 - s24),
        l2=cc + ee,
    )


def body_wrench(va, rates, hm: HubMoments, a: Aero):
    """The aerodynamic force and moment in body axes (module docstring).

    Args:
        va: (u, v, w), the body-frame velocity of the vehicle relative to the air [m/s].
        rates: (p, q, r), body rates [rad/s].
        hm: the hubs' moments of the rotor speeds (:func:`hub_moments`).
        a: the coefficients (:class:`~jaxquad.physics.aero_params.Aero`).

    Returns:
        (Fx, Fy, Fz) [N] and (Mx, My, Mz) [N m], body axes; scalars.
    """
    u, v, wz = va
    p, q, r = rates
    # sum_i w_i (v_a + Omega x r_i)
    Ax = hm.S * u - r * hm.Sy
    Ay = hm.S * v + r * hm.Sx
    Az = hm.S * wz + p * hm.Sy - q * hm.Sx
    uv2 = u * u + v * v
    n = _norm(uv2, wz)
    lift = 4.0 * a.k_h * (uv2 + r * r * hm.l2)
    lift_moment = -4.0 * a.k_h * hm.l2 * r  # times (u, v) about (x, y)
    force = (
        -n * a.c_Dx * u - a.k_d * Ax,
        -n * a.c_Dy * v - a.k_d * Ay,
        -n * a.c_Dz * wz - a.k_z * Az + lift,
    )
    moment = (
        # sum r_i x H_i: only the axial H_iz acts about x and y (the hubs lie in the CoM's
        # plane), only the in-plane H_ix, H_iy about z; then the lift's and the flapping
        # moments
        -a.k_z * (wz * hm.Sy + p * hm.Syy - q * hm.Sxy) + lift_moment * u - a.k_flap * Ay,
        a.k_z * (wz * hm.Sx + p * hm.Sxy - q * hm.Sxx) + lift_moment * v + a.k_flap * Ax,
        -a.k_d * (v * hm.Sx - u * hm.Sy + r * hm.l2 * hm.S),
    )
    return force, moment


def wrench(s: State, hm: HubMoments, air, a: Aero):
    """The aerodynamic wrench on the plant, in the frames the plant integrates.

    Args:
        s: the plant state (z-y-x angles, world velocity, rates taken as body rates).
        hm: the hubs' moments of the rotor speeds realised over the step
            (:func:`hub_moments` of the speeds [rad/s], ``plant.frame`` and ``plant.l``).
        air: (x, y, z) velocity of the air in the world frame [m/s] (the wind's
            ``WindState.velocity``), or None for still air.
        a: the coefficients (``Params.aero``).

    Returns:
        ((fx, fy, fz) world-frame force [N], (tx, ty, tz) body torques [N m]): the fields of
        an environment's :class:`~jaxquad.environment.base.Wrench`.
    """
    R = rotation(s.phi, s.theta, s.psi)
    vx, vy, vz = s.dx, s.dy, s.dz
    if air is not None:
        vx, vy, vz = vx - air[0], vy - air[1], vz - air[2]
    rates = (s.dphi, s.dtheta, s.dpsi)
    force, moment = body_wrench(to_body(R, vx, vy, vz), rates, hm, a)
    return to_world(R, *force), moment
