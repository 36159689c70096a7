"""What every sliding-variable controller shares, and the model's equivalent control.

Per channel, with output y and reference r: e = r - y, sigma = c e + de, and

    dsigma = h(t, s) + gu(t, s) u            (SPEC 5; gu < 0 in every channel)

:class:`SlidingLaw` computes sigma for the four channels, runs one channel law per channel
(:meth:`SlidingLaw.channel`: sigma -> the law's output v and its next state) and turns v into
the input (:meth:`SlidingLaw.input`). By default through the nominal model's equivalent
control, u = (v - h_model) / gu_model, so that dsigma = h_eff + k_eff v with k_eff = 1 and
h_eff = 0 for a perfect model (:func:`equivalent_input`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax.numpy as jnp

from jaxquad._xla.fusion import once
from jaxquad._xla.trig import sincos
from jaxquad.control.base import ControlOutput
from jaxquad.physics.dynamics import angular_drift
from jaxquad.physics.params import ChannelGains, Gains
from jaxquad.physics.state import Channels, State, channel_outputs
from jaxquad.physics.vehicle import Model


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
        dr, ddr: reference rates and accelerations. c: sliding slopes [1/s] (zeros give the
            error's second derivative: dde = h + gu u).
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


def equivalent_input(v: Channels, obs, c: Channels, model: Model, aero_moment: str) -> Channels:
    """u = (v - h_model) / gu_model per channel: the nominal dynamics cancelled, v left.

    h_model uses the residual rotor speed of the previous control interval (SPEC 7), the
    only one the controller knows."""
    h, gu = affine_terms(obs.s, obs.Wr, obs.dr, obs.ddr, c, model, aero_moment)
    return Channels(*((vi - hi) / gi for vi, hi, gi in zip(v, h, gu)))


def equivalent_closed_loop(plant: Affine, model_terms):
    """(h_eff, k_eff) of a law acting through :func:`equivalent_input`: k = gu_plant /
    gu_model, h = h_plant - k h_model."""
    hm, gm = model_terms()
    k = Channels(*(a / b for a, b in zip(plant.gu, gm)))
    h = Channels(*(a - ki * b for a, ki, b in zip(plant.h, k, hm)))
    return h, k


def per_channel(gains: Gains) -> Channels:
    """The four channels' :class:`ChannelGains` as :class:`Channels`."""
    return Channels(gains.z, gains.phi, gains.theta, gains.psi)


@dataclass(frozen=True)
class SlidingLaw:
    """A controller on the sliding variables: gains ``Params.gains``, one channel law per
    channel (:meth:`channel`, :meth:`channel_init`), the input through :meth:`input`.

    Class attributes of a subclass: ``GAINS``, the public names of the gains it reads (the
    others are refused for it); ``STABILITY``, whether condition (3.4) applies
    (:meth:`closed_loop`). ``aero_moment`` is the drag form of the model the law uses
    (static: ``Settings.aero_moment``).
    """

    aero_moment: str = "signed"
    GAINS = ("c",)
    STABILITY = False

    def gains(self, params) -> Gains:
        """The gain leaves: ``params.gains``."""
        return params.gains

    def slopes(self, gains: Gains) -> Channels:
        """The sliding slopes c [1/s] of the four channels."""
        return Channels(gains.z.c, gains.phi.c, gains.theta.c, gains.psi.c)

    def channel_init(self, g: ChannelGains, dtype):
        """One channel's state at t = 0 (default: a zero integral term)."""
        return jnp.zeros((), dtype)

    def channel(self, state, sigma, g: ChannelGains, dt, surrogate):
        """One channel's law at one sample: ``(v, next state)``."""
        raise NotImplementedError

    def init(self, params, dtype) -> Channels:
        """Every channel's state at t = 0."""
        return Channels(*(self.channel_init(g, dtype) for g in per_channel(self.gains(params))))

    def step(self, state: Channels, obs, params, dt, surrogate) -> ControlOutput:
        """One control sample (the :mod:`jaxquad.control.base` interface).

        Args:
            state: the channels' states at this sample. obs:
                :class:`~jaxquad.control.base.Observation`. params: parameter tree (gains and
                the nominal ``model``). dt: sample time [s]. surrogate:
                :class:`~jaxquad.control.base.Surrogate`.

        Returns:
            :class:`~jaxquad.control.base.ControlOutput`: u [N, N m], the next states, sigma.
        """
        gains = self.gains(params)
        c = self.slopes(gains)
        sigma = sliding_variables(obs.s, obs.r, obs.dr, c)
        out = [
            self.channel(xi, si, gi, dt, surrogate)
            for xi, si, gi in zip(state, sigma, per_channel(gains))
        ]
        v = Channels(*(o[0] for o in out))
        nxt = Channels(*(o[1] for o in out))
        return ControlOutput(self.input(v, obs, c, params.model), nxt, sigma)

    def input(self, v: Channels, obs, c: Channels, model: Model) -> Channels:
        """The commanded input for law outputs v: the model's equivalent control."""
        return equivalent_input(v, obs, c, model, self.aero_moment)

    def closed_loop(self, plant: Affine, model_terms):
        """(h, k) of ``dsigma = h + k v``, or None where (3.4) does not apply."""
        return equivalent_closed_loop(plant, model_terms) if self.STABILITY else None
