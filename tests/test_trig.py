"""The plant's sincos against numpy's libm, its derivatives, and the once() fusion hint."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxquad._xla.fusion import once
from jaxquad._xla.trig import sincos


def _within(got, exact, x, dtype):
    """|got - exact| <= 2 ulp(exact) + 4 |x| eps^2: two ulp, plus the absolute error a
    three-part pi/2 leaves in the reduced argument (visible only near the zeros, x ~ k pi)."""
    eps = np.finfo(dtype).eps
    bound = (
        2 * np.spacing(np.abs(exact).astype(dtype)).astype(np.float64) + 4 * np.abs(x) * eps * eps
    )
    return np.abs(got.astype(np.float64) - exact) <= bound


@pytest.mark.parametrize("dtype, limit", [(np.float32, 1e3), (np.float64, 1e6)])
def test_sincos_is_within_two_ulp_of_libm(dtype, limit):
    rng = np.random.default_rng(7)
    x = np.concatenate(
        [
            rng.uniform(-np.pi / 2, np.pi / 2, 20000),
            rng.uniform(-limit, limit, 20000),
            np.arange(-40, 41) * np.pi / 4,
        ]
    ).astype(dtype)  # quadrant boundaries too
    s, c = (np.asarray(v) for v in jax.jit(sincos)(jnp.asarray(x)))
    assert s.dtype == dtype and c.dtype == dtype
    exact = x.astype(np.float64)  # libm in float64 is exact to < 1 ulp of float32
    assert np.all(_within(s, np.sin(exact), exact, dtype))
    assert np.all(_within(c, np.cos(exact), exact, dtype))


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_sincos_never_exceeds_one(dtype):
    """Near the peaks (cos of a small angle, sin near pi/2) the polynomial's sum rounds at
    magnitude pi/2; unclipped, ~0.3 % of float32 cosines of angles in [3e-6, 1e-4] read
    1 + 1 ulp."""
    x = np.concatenate(
        [
            np.geomspace(1e-8, 1e-3, 200000),
            np.pi / 2 + np.linspace(-1e-3, 1e-3, 20001),
            np.pi + np.linspace(-1e-3, 1e-3, 20001),
        ]
    ).astype(dtype)
    s, c = (np.asarray(v) for v in jax.jit(sincos)(jnp.asarray(np.concatenate([x, -x]))))
    assert np.abs(s).max() <= 1.0 and np.abs(c).max() <= 1.0


@pytest.mark.skipif(
    np.finfo(np.longdouble).eps >= np.finfo(np.float64).eps,
    reason="needs an extended-precision long double (x86) as the reference",
)
def test_float64_sincos_is_within_two_ulp_of_the_exact_value():
    """Against 64-bit-mantissa long double, a sharper reference than libm: the float64
    reduction rounded twice exceeded 2 ulp for ~40 in 10^6 arguments below 1e6 (up to 2.35
    ulp); with its first rounding recovered (Fast2Sum) none does."""
    x = np.random.default_rng(11).uniform(-1e6, 1e6, 1_000_000)
    s, c = (np.asarray(v) for v in jax.jit(sincos)(jnp.asarray(x)))
    wide = x.astype(np.longdouble)
    for got, exact in ((s, np.sin(wide)), (c, np.cos(wide))):
        ulp = np.spacing(np.abs(exact).astype(np.float64)).astype(np.longdouble)
        assert np.max(np.abs(got.astype(np.longdouble) - exact) / ulp) <= 2.0


def test_sincos_of_non_finite_is_nan():
    s, c = sincos(jnp.asarray([np.inf, -np.inf, np.nan]))
    assert np.all(np.isnan(np.asarray(s))) and np.all(np.isnan(np.asarray(c)))


def test_sincos_derivatives_are_cos_and_minus_sin():
    x = jnp.linspace(-7.0, 7.0, 57)
    ds = jax.vmap(jax.grad(lambda v: sincos(v)[0]))(x)
    dc = jax.vmap(jax.grad(lambda v: sincos(v)[1]))(x)
    np.testing.assert_allclose(ds, np.cos(np.asarray(x)), rtol=0, atol=1e-14)
    np.testing.assert_allclose(dc, -np.sin(np.asarray(x)), rtol=0, atol=1e-14)


def test_once_is_the_identity_bit_for_bit_and_for_gradients():
    rng = np.random.default_rng(3)
    for dtype, tiny in ((np.float32, 1e-40), (np.float64, 5e-324)):
        special = [0.0, -0.0, 1e-30, 3e38, tiny, -tiny, np.inf, -np.inf, np.nan]
        x = np.concatenate([rng.normal(0, 1e3, 1000), special]).astype(dtype)
        y = np.asarray(jax.jit(once)(jnp.asarray(x)))
        # the same bits: signed zeros, subnormals, infinities and NaN included
        np.testing.assert_array_equal(
            y.view(np.uint64 if dtype == np.float64 else np.uint32),
            x.view(np.uint64 if dtype == np.float64 else np.uint32),
        )
    assert float(jax.grad(lambda v: once(v) ** 2)(3.0)) == 6.0


def test_once_makes_xla_compute_a_shared_value_once():
    """The hint's purpose: a sine read by two outputs is computed in one kernel, not copied
    into both (checked in the optimised HLO; without once XLA duplicates it)."""
    x = jnp.ones(1000, jnp.float32)

    def two_outputs(hint):
        def f(v):
            y = hint(jnp.sin(v))
            return y * 2.0, y + 3.0

        return jax.jit(f).lower(x).compile().as_text().count(" sine(")

    assert two_outputs(lambda v: v) == 2
    assert two_outputs(once) == 1
