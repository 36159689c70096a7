"""Sliding variables, affine terms and the super-twisting law."""

import jax
import jax.numpy as jnp
import numpy as np

from jaxquad.control.base import Observation, Surrogate
from jaxquad.control.registry import make_controller
from jaxquad.control.super_twisting import (
    affine_terms,
    signed_sqrt,
    smooth_signed_sqrt,
    super_twisting,
)
from jaxquad.physics.dynamics import vector_field
from jaxquad.physics.mixer import realised_input, rotor_commands
from jaxquad.physics.params import ChannelGains, Gains, Params
from jaxquad.physics.state import Channels, State, channel_outputs
from jaxquad.physics.vehicle import Model, Plant
from jaxquad.references.angles import with_derivatives

S = State(
    z=0.3, phi=0.12, theta=-0.08, psi=0.2, dx=0.1, dy=-0.2, dz=0.4, dphi=0.5, dtheta=-0.3, dpsi=0.2
)
C = Channels(3.0, 3.0, 3.0, 3.0)


def _dsigma(s, u, Wr, dr, ddr, plant):
    """dsigma = c (dr - dy) + ddr - ddy, with ddy from the plant's vector field."""
    acc = vector_field(
        0.0, s, realised_input(rotor_commands(u, plant, np.inf), plant)._replace(Wr=Wr), plant
    )
    ddy = Channels(acc.dz, acc.dphi, acc.dtheta, acc.dpsi)
    _, dy = channel_outputs(s)
    return Channels(*(c * (a - b) + d - e for c, a, b, d, e in zip(C, dr, dy, ddr, ddy)))


def _control(law, s, Wr, r, dr, ddr, w, gains, model, dt):
    """One sample of the registered controller ``law``: (u, w_next, sigma)."""
    params = Params(model=model, gains=gains)
    out = make_controller(law).step(w, Observation(s, Wr, r, dr, ddr), params, dt, Surrogate())
    return out.u, out.state, out.diagnostics


def test_dsigma_is_affine_with_the_spec_h_and_gu():
    plant = Plant()
    r, dr, ddr = with_derivatives("attitude", jnp.asarray(0.7), None)
    Wr = 12.0
    h, gu = affine_terms(S, Wr, dr, ddr, C, plant, "signed")
    for u in (Channels(5.0, 0.01, -0.02, 0.003), Channels(7.0, -0.03, 0.0, -0.001)):
        want = _dsigma(S, u, Wr, dr, ddr, plant)
        got = Channels(*(hi + gi * ui for hi, gi, ui in zip(h, gu, u)))
        assert np.allclose(got, want, rtol=1e-12, atol=1e-12)


def test_equivalent_law_with_exact_model_makes_dsigma_equal_v():
    plant = Plant()
    r, dr, ddr = with_derivatives("attitude", jnp.asarray(0.7), None)
    w = Channels(0.5, -0.2, 0.1, 0.3)
    gains = Gains()
    u, _, sigma = _control("equivalent", S, 12.0, r, dr, ddr, w, gains, plant, 1e-3)
    v = Channels(
        *(
            -g.lam * signed_sqrt(s) + wi
            for g, s, wi in zip((gains.z, gains.phi, gains.theta, gains.psi), sigma, w)
        )
    )
    assert np.allclose(_dsigma(S, u, 12.0, dr, ddr, plant), v, rtol=1e-10, atol=1e-10)


def test_paper_law_input_is_minus_v():
    r, dr, ddr = with_derivatives("attitude", jnp.asarray(0.3), None)
    w = Channels(0.5, -0.2, 0.1, 0.3)
    gains = Gains()
    u, _, sigma = _control("paper", S, 0.0, r, dr, ddr, w, gains, Model(), 1e-3)
    assert np.isclose(u.z, gains.z.lam * signed_sqrt(sigma.z) - w.z)


def test_super_twisting_integral_and_saturation_logic():
    g = ChannelGains(lam=2.0, alpha=3.0, u_max=np.inf)
    v, w1 = super_twisting(0.25, 0.1, g, 0.01)
    assert np.isclose(v, -2.0 * 0.5 + 0.1) and np.isclose(w1, 0.1 - 0.01 * 3.0)
    sat = ChannelGains(lam=2.0, alpha=3.0, u_max=0.5)  # |v| = 0.9 > U_M: dw = -v
    v, w1 = super_twisting(0.25, 0.1, sat, 0.01)
    assert np.isclose(w1, 0.1 - 0.01 * v)


def test_signed_sqrt_has_zero_not_nan_gradient_at_zero():
    grad = jax.grad(signed_sqrt)(0.0)
    assert grad == 0.0
    assert np.isclose(jax.grad(signed_sqrt)(0.04), 0.5 / 0.2)


def test_smooth_signed_sqrt_derivatives_match_finite_differences():
    # the hand-written JVP (closed form) against central differences of the SPEC 6 formula
    # s / (s^2 + eps^2)^(1/4), first and second order, in both arguments
    def spec6(s, eps):
        return s / (s * s + eps * eps) ** 0.25

    for s, eps in ((0.0, 0.1), (-0.3, 0.05), (2.0, 0.5), (1e-3, 1e-2)):
        h = 1e-4 * eps  # the function varies on the scale eps
        assert np.isclose(smooth_signed_sqrt(s, eps), spec6(s, eps), rtol=1e-15)
        ds, de = jax.grad(smooth_signed_sqrt, argnums=(0, 1))(s, eps)
        # each argument alone (the other's tangent then is a symbolic zero)
        assert jax.grad(smooth_signed_sqrt, argnums=0)(s, eps) == ds
        assert jax.grad(smooth_signed_sqrt, argnums=1)(s, eps) == de
        assert np.isclose(ds, (spec6(s + h, eps) - spec6(s - h, eps)) / (2 * h), rtol=1e-7)
        assert np.isclose(
            de, (spec6(s, eps + h) - spec6(s, eps - h)) / (2 * h), rtol=1e-7, atol=1e-9
        )
        d2 = jax.grad(jax.grad(smooth_signed_sqrt))(s, eps)
        h = 1e-2 * eps
        want = (spec6(s + h, eps) - 2 * spec6(s, eps) + spec6(s - h, eps)) / h**2
        assert np.isclose(d2, want, rtol=1e-3, atol=1e-6 * abs(ds) / eps)
    # under vmap with eps unbatched and not differentiated (how the tuner calls it)
    s = jnp.linspace(-1.0, 1.0, 7)
    g = jax.vmap(jax.grad(smooth_signed_sqrt), in_axes=(0, None))(s, 0.2)
    np.testing.assert_allclose(g, jax.vmap(jax.grad(spec6), in_axes=(0, None))(s, 0.2), rtol=1e-13)


def test_reference_derivatives_come_from_autodiff():
    t = jnp.asarray(1.3)
    r, dr, ddr = with_derivatives("attitude", t, None)
    assert np.isclose(dr.phi, 0.174 * np.cos(1.3)) and np.isclose(ddr.phi, -0.174 * np.sin(1.3))
    assert np.isclose(dr.z, 1.0) and ddr.z == 0.0
