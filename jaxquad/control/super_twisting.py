"""Sliding variables and the super-twisting controller (SPEC 5-6, eq 3.3 corrected).

Per channel, with output y, reference r: e = r - y, sigma = c e + de, and

    dsigma = h(t, s) + gu(t, s) u            (SPEC 5; gu < 0 in every channel)

The super-twisting output v (eq 3.3, Levant's form with saturation logic):

    v  = -lambda |sigma|^(1/2) sign(sigma) + w
    dw = -v                   if |v| > U_M
    dw = -alpha sign(sigma)   otherwise

:class:`SuperTwistingLaw` is what the two controllers built on it share; they differ in how
v becomes the input: :mod:`jaxquad.control.paper` (u = -v, so dsigma = h + |gu| v) and
:mod:`jaxquad.control.equivalent` (u = (v - h_model)/gu_model, so dsigma = h_eff + k_eff v).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax.custom_derivatives import SymbolicZero

from jaxquad._xla.fusion import once
from jaxquad._xla.trig import sincos
from jaxquad.control.base import ControlOutput
from jaxquad.physics.dynamics import angular_drift
from jaxquad.physics.params import ChannelGains, Gains, Model
from jaxquad.physics.state import Channels, State, channel_outputs


def signed_sqrt(s):
    """|s|^(1/2) sign(s), with a zero (not NaN) derivative at s = 0."""
    zero = s == 0
    safe = jnp.where(zero, 1.0, s)
    return jnp.where(zero, 0.0, jnp.sign(safe) * jnp.sqrt(jnp.abs(safe)))


@jax.custom_jvp
def smooth_signed_sqrt(s, eps):
    """Smooth surrogate of |s|^(1/2) sign(s): s / (s^2 + eps^2)^(1/4) (SPEC 6)."""
    return s * (1.0 / jnp.sqrt(jnp.sqrt(s * s + eps * eps)))


def _smooth_signed_sqrt_jvp(primals, tangents):
    # The closed form, with q = s^2 + eps^2 and g = q^(-1/4):
    #   d/ds = g (s^2/2 + eps^2) / q,   d/deps = -g s eps / (2 q).
    # Left to autodiff, the chain of two square roots and a division gave the backward pass
    # of the tuner 30 kernels per step (XLA never duplicates a division or a root, so each
    # intermediate cotangent became a buffer); this gives 12 (benchmarks/README.md).
    # (symbolic zeros: the width eps is a constant of the tuning objective, and an
    # instantiated zero tangent would cost a product and a residual per sample)
    s, eps = primals
    ds, deps = tangents
    q = s * s + eps * eps
    g = 1.0 / jnp.sqrt(jnp.sqrt(q))
    h = g / q
    y = s * g
    terms = []
    if not isinstance(ds, SymbolicZero):
        terms.append(ds * (h * (0.5 * s * s + eps * eps)))
    if not isinstance(deps, SymbolicZero):
        terms.append(-deps * (0.5 * s * eps * h))
    # (jax calls the rule only when some tangent is nonzero, so terms is never empty)
    return y, sum(terms[1:], terms[0])


smooth_signed_sqrt.defjvp(_smooth_signed_sqrt_jvp, symbolic_zeros=True)


@jax.custom_jvp
def straight_through_sign(s, eps):
    """sign(s) forward; the derivative of tanh(s/eps) backward (straight-through surrogate)."""
    return jnp.sign(s)


@straight_through_sign.defjvp
def _straight_through_sign_jvp(primals, tangents):
    s, eps = primals
    ds, _ = tangents
    return jnp.sign(s), ds / eps * (1.0 - jnp.tanh(s / eps) ** 2)


@jax.custom_jvp
def straight_through_signed_sqrt(s, eps):
    """|s|^(1/2) sign(s) forward; the derivative of s/(s^2 + eps^2)^(1/4) backward."""
    return signed_sqrt(s)


@straight_through_signed_sqrt.defjvp
def _straight_through_signed_sqrt_jvp(primals, tangents):
    s, eps = primals
    ds, _ = tangents
    r = s * s + eps * eps
    return signed_sqrt(s), ds * (0.5 * s * s + eps * eps) / (r * jnp.sqrt(jnp.sqrt(r)))


class Affine(NamedTuple):
    """dsigma = h + gu * u for each channel (SPEC 5)."""

    h: Channels
    gu: Channels


def sliding_variables(s: State, r: Channels, dr: Channels, c: Channels) -> Channels:
    """sigma = c e + de per channel, e = r - y, de = dr - dy."""
    y, dy = channel_outputs(s)
    return Channels(
        *(ci * (ri - yi) + (dri - dyi) for ci, ri, yi, dri, dyi in zip(c, r, y, dr, dy))
    )


def affine_terms(
    s: State, Wr, dr: Channels, ddr: Channels, c: Channels, v: Model, aero_moment: str
) -> Affine:
    """h and gu of each channel (SPEC 5) for vehicle constants v.

    Args:
        s: (measured) state. Wr: residual rotor speed [rad/s] used for the gyroscopic term.
        dr, ddr: reference rates and accelerations. c: sliding slopes [1/s].
        v: vehicle constants (the model's for the controller, the plant's for analysis).
        aero_moment: drag form (static).
    """
    drift_phi, drift_theta, drift_psi = angular_drift(s, Wr, v, aero_moment)
    h = Channels(
        z=c.z * (dr.z - s.dz) + ddr.z + v.k3 / v.m * s.dz + v.g,
        phi=c.phi * (dr.phi - s.dphi) + ddr.phi - drift_phi,
        theta=c.theta * (dr.theta - s.dtheta) + ddr.theta - drift_theta,
        psi=c.psi * (dr.psi - s.dpsi) + ddr.psi - drift_psi,
    )
    cphi, cth = once(sincos(s.phi)[1]), once(sincos(s.theta)[1])
    gu = Channels(
        z=-cphi * cth / v.m,
        phi=-1.0 / v.Ixx + 0 * s.phi,
        theta=-1.0 / v.Iyy + 0 * s.phi,
        psi=-1.0 / v.Izz + 0 * s.phi,
    )
    return Affine(h, gu)


def super_twisting(sigma, w, g: ChannelGains, dt, smooth=False, eps=None):
    """One sample of the super-twisting algorithm for one channel.

    Args:
        sigma: sliding variable. w: integral term at this sample. g: the channel's gains.
        dt: controller sample time [s] (explicit Euler for w, SPEC 7).
        smooth: False (the true law), True (the SPEC 6 surrogate of width ``eps``) or
            ``"straight-through"`` (the true law forward, the surrogate's derivatives
            backward: values are the true law's, gradients those of the surrogate).

    Returns:
        (v, w_next): the output at this sample and the integral term at the next one.
    """
    if smooth == "straight-through":
        root, sgn = straight_through_signed_sqrt(sigma, eps), straight_through_sign(sigma, eps)
    elif smooth:
        root, sgn = smooth_signed_sqrt(sigma, eps), jnp.tanh(sigma * (1.0 / eps))
    else:
        root, sgn = signed_sqrt(sigma), jnp.sign(sigma)
    v = -g.lam * root + w
    dw = jnp.where(jnp.abs(v) > g.u_max, -v, -g.alpha * sgn)
    return v, w + dt * dw


@dataclass(frozen=True)
class SuperTwistingLaw:
    """What the two super-twisting controllers share: gains ``Params.gains`` (per channel
    lambda, alpha, c, u_max), state the integral terms w (one per channel, zero at t = 0), and
    the super-twisting output v of every channel at a sample.

    Subclasses turn v into the commanded input (:meth:`input`) and say what the closed loop
    ``dsigma = h + k v`` is (:meth:`closed_loop`). ``aero_moment`` is the drag form of the
    model the law uses (static: ``Settings.aero_moment``).
    """

    aero_moment: str = "signed"

    def gains(self, params) -> Gains:
        """The gain leaves: ``params.gains``."""
        return params.gains

    def init(self, params, dtype) -> Channels:
        """The integral terms w at t = 0: zero in every channel."""
        zero = jnp.zeros((), dtype)
        return Channels(zero, zero, zero, zero)

    def slopes(self, gains: Gains) -> Channels:
        """The sliding slopes c [1/s] of the four channels."""
        return Channels(gains.z.c, gains.phi.c, gains.theta.c, gains.psi.c)

    def step(self, w: Channels, obs, params, dt, surrogate) -> ControlOutput:
        """One control sample (the :mod:`jaxquad.control.base` interface).

        Args:
            w: integral terms at this sample. obs: :class:`~jaxquad.control.base.Observation`.
            params: parameter tree (gains and the nominal ``model``). dt: sample time [s].
            surrogate: :class:`~jaxquad.control.base.Surrogate`.

        Returns:
            :class:`~jaxquad.control.base.ControlOutput`: u [N, N m], the next w, sigma.
        """
        gains = self.gains(params)
        per = Channels(gains.z, gains.phi, gains.theta, gains.psi)
        c = self.slopes(gains)
        sigma = sliding_variables(obs.s, obs.r, obs.dr, c)
        out = [
            super_twisting(si, wi, gi, dt, surrogate.mode, surrogate.eps)
            for si, wi, gi in zip(sigma, w, per)
        ]
        v = Channels(*(o[0] for o in out))
        w_next = Channels(*(o[1] for o in out))
        u = self.input(v, obs, c, params.model)
        return ControlOutput(u, w_next, sigma)

    def input(self, v: Channels, obs, c: Channels, model: Model) -> Channels:
        """The commanded input for super-twisting outputs v."""
        raise NotImplementedError

    def closed_loop(self, plant: Affine, model_terms):
        """(h, k) of ``dsigma = h + k v`` from the plant's affine terms and a function giving
        the model's (called only where the law uses them)."""
        raise NotImplementedError
