"""What a spec draws is the same on every CPU: grid axes, Monte Carlo samples and the tuner's
start do not depend on which SIMD kernels numpy picked for the machine.

Checked two ways: against independent references (correctly rounded powers from
``decimal``, scipy's truncated normal), and by drawing the same values in a second process
whose numpy has its AVX-512 kernels turned off (``NPY_DISABLE_CPU_FEATURES``): the bits
must agree, while numpy's own ``exp`` shows that the switch took effect. On a CPU without
AVX-512 there is nothing to turn off and the second check is skipped."""

import contextlib
import io
import json
import math
import os
import subprocess
import sys
from decimal import Decimal, localcontext

import numpy as np
import pytest
from scipy import stats

from jaxquad import portable

# What the second process draws: the quick sweep's lambda axis, lognormal and truncated
# normal samples, the tuner's log-gains round trip, and numpy's own exp of the same values.
_DRAW = """
import json, sys
import numpy as np
from jaxquad import portable
from jaxquad.spec.distributions import Distribution
u = np.random.default_rng(7).uniform(size=4000)
x = np.linspace(-3.0, 3.0, 4000)
out = {
    "logspace": portable.logspace(-0.5, 2.5, 12).tobytes().hex(),
    "lognormal": Distribution("plant.m", "lognormal", {"median": 1.0, "sigma": 0.3}).ppf(u),
    "truncnormal": Distribution(
        "plant.m", "truncnormal", {"mean": 1.0, "std": 0.2, "low": 0.7, "high": 1.6}
    ).ppf(u),
    "exp_log": portable.exp(portable.log(np.abs(x) + 0.1)),
    "sin_cos": portable.sin(x) + portable.cos(x),
    "numpy_exp": np.exp(x),
}
json.dump({k: (v if isinstance(v, str) else v.tobytes().hex()) for k, v in out.items()},
          sys.stdout)
"""


def _draw(env_extra: dict) -> dict:
    env = {**os.environ, **env_extra}
    done = subprocess.run(
        [sys.executable, "-c", _DRAW], env=env, capture_output=True, text=True, check=True
    )
    return json.loads(done.stdout)


def _draw_here() -> dict:
    """The same draws in this process, whose numpy dispatches to this CPU's kernels."""
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        exec(_DRAW, {})
    return json.loads(printed.getvalue())


def _avx512_kernels() -> list[str]:
    """numpy's dispatch targets on this CPU that belong to AVX-512 (empty without it)."""
    from numpy._core import _multiarray_umath as um

    found = um.__cpu_features__
    return [f for f in um.__cpu_dispatch__ if found.get(f) and f.startswith(("AVX512", "X86_V4"))]


def test_drawn_values_are_the_same_bits_without_numpys_avx512_kernels():
    kernels = _avx512_kernels()
    if not kernels:
        pytest.skip("this CPU has no AVX-512 kernels for numpy to turn off")
    here, there = _draw_here(), _draw({"NPY_DISABLE_CPU_FEATURES": " ".join(kernels)})
    assert here.pop("numpy_exp") != there.pop("numpy_exp"), "the switch changed nothing"
    assert here == there


def test_logspace_is_the_correctly_rounded_powers_of_ten():
    for start, stop, num in [(-0.5, 2.5, 12), (-1.0, 5.0, 10), (-3.0, 3.0, 61)]:
        got = portable.logspace(start, stop, num)
        with localcontext() as ctx:
            ctx.prec = 50
            want = [float(Decimal(10) ** Decimal(float(e))) for e in np.linspace(start, stop, num)]
        assert got.tolist() == want


def test_truncated_normal_inverse_cdf_matches_scipy_and_inverts_its_cdf():
    u = np.linspace(1e-9, 1 - 1e-9, 2001)
    windows = [(-2.0, 2.0), (-1.5, 2.0), (0.5, 3.0), (3.0, 6.0), (-6.0, -3.0), (-10.0, 10.0)]
    # tens of standard deviations out, where Phi itself underflows to 0 (a truncated normal of
    # std 0.01 on [0.5, 0.6] around 0 is the window (50, 60))
    windows += [(37.5, 38.0), (38.0, 39.0), (50.0, 60.0), (-60.0, -50.0), (-3.0, 30.0)]
    for lo, hi in windows:
        x = portable.truncnorm_ppf(u, lo, hi)
        np.testing.assert_allclose(x, stats.truncnorm.ppf(u, lo, hi), rtol=1e-9, atol=1e-14)
        np.testing.assert_allclose(stats.truncnorm.cdf(x, lo, hi), u, rtol=0, atol=2e-12)
        assert np.all((x >= lo) & (x <= hi)) and np.all(np.diff(x) >= 0), (lo, hi)


def test_the_elementwise_functions_keep_shape_and_agree_with_numpy_to_an_ulp():
    x = np.linspace(-3.0, 3.0, 24).reshape(4, 6)
    for mine, ref in [(portable.exp, np.exp), (portable.sin, np.sin), (portable.cos, np.cos)]:
        got = mine(x)
        assert got.shape == x.shape and got.dtype == np.float64
        np.testing.assert_allclose(got, ref(x), rtol=2.3e-16, atol=1e-300)
    assert portable.log(np.e * np.ones(3)).tolist() == [1.0, 1.0, 1.0]
    assert portable.exp(0.0).shape == () and portable.exp([]).shape == (0,)


def test_out_of_range_and_non_finite_values_give_numpys_answers_not_errors():
    # a diverging gradient step's log-gains, a zero gain, an infinite angle: what numpy gives
    x = np.array([1000.0, -1000.0, np.inf, -np.inf, np.nan])
    with np.errstate(all="ignore"):
        np.testing.assert_array_equal(portable.exp(x), np.exp(x))
        for v in [0.0, -1.0, np.inf, np.nan, 1e-320]:
            np.testing.assert_array_equal(portable.log(v), np.log(v))
        nonfinite = np.array([np.inf, -np.inf, np.nan])
        for fn, ref in [(portable.sin, np.sin), (portable.cos, np.cos)]:
            np.testing.assert_array_equal(fn(nonfinite), ref(nonfinite))
        assert portable.logspace(300.0, 400.0, 3).tolist() == [1e300, math.inf, math.inf]
