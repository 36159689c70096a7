"""Equivalent control plus super-twisting: u = (v - h_model) / gu_model per channel.

The model's affine terms (SPEC 5) cancel the nominal dynamics, so the closed loop is
dsigma = h_eff + k_eff v with k_eff = gu_plant / gu_model (1 for a perfect model) and
h_eff = h_plant - k_eff h_model. h_model uses the residual rotor speed of the previous
control interval (SPEC 7), the only one the controller knows.
"""

from __future__ import annotations

from dataclasses import dataclass

from jaxquad.control.super_twisting import Affine, SuperTwistingLaw, affine_terms
from jaxquad.physics.state import Channels


@dataclass(frozen=True)
class EquivalentSuperTwisting(SuperTwistingLaw):
    """Model-based equivalent control + super-twisting (``Settings.law = "equivalent"``)."""

    def input(self, v, obs, c, model) -> Channels:
        h, gu = affine_terms(obs.s, obs.Wr, obs.dr, obs.ddr, c, model, self.aero_moment)
        return Channels(*((vi - hi) / gi for vi, hi, gi in zip(v, h, gu)))

    def closed_loop(self, plant: Affine, model_terms):
        """k = gu_plant / gu_model, h = h_plant - k h_model."""
        hm, gm = model_terms()
        k = Channels(*(a / b for a, b in zip(plant.gu, gm)))
        h = Channels(*(a - ki * b for a, ki, b in zip(plant.h, k, hm)))
        return h, k
