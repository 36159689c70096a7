"""Cheap counter-based normal draws for the per-sample noise of wind and sensors.

``jax.random.normal(fold_in(key, k), (n,))`` costs a Threefry-2x32 hash (20 rounds) per key
derivation and per pair of words: for the ~17 draws a control sample of wind and sensing
needs, several times the whole plant step (benchmarks/README.md, item 26). Here each draw
is one application of Wellons' ``triple32`` integer hash (three xor-shift-multiply rounds,
bias ~0.02, near the best known for 32-bit hashes) to a counter, after two to derive the
sample's base from the variant's key, the sample index and a stream tag; uniform ->
normal by the Box-Muller transform.

Not cryptographic, and not the same numbers as ``jax.random``: statistically a fine source
of simulation noise (``tests/test_realism.py`` checks moments, the distribution and the
independence of samples and streams), reproducible per (key, sample, stream, draw), so a
variant's draws never depend on its batch or chunk.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxquad._xla.fusion import once
from jaxquad._xla.trig import sincos

_GOLDEN = np.uint32(0x9E3779B9)
_STREAM = np.uint32(0x85EBCA6B)


def triple32(x):
    """Wellons' triple32 hash of uint32 x (elementwise)."""
    x = x ^ (x >> 17)
    x = x * np.uint32(0xED5AD4BB)
    x = x ^ (x >> 11)
    x = x * np.uint32(0xAC4C1B51)
    x = x ^ (x >> 15)
    x = x * np.uint32(0x31848BAB)
    return x ^ (x >> 14)


def _word(v: int) -> np.uint32:
    """A Python integer as a uint32 constant, modulo 2^32 (numpy warns on overflow)."""
    return np.uint32(v % 2**32)


def _materialised(words):
    """uint32 words computed once and read by every draw: :func:`once` on their bits (a
    float32 view; ``once`` returns any bit pattern unchanged), since XLA would otherwise copy
    the key derivation into each draw's loop."""
    as_float = jax.lax.bitcast_convert_type(words, jnp.float32)
    return jax.lax.bitcast_convert_type(once(as_float), jnp.uint32)


def uniforms(key, k, stream: int, n: int, dtype) -> list:
    """n uniform draws in (0, 1) of sample k (int32) for ``stream`` (a small int tag).

    Args:
        key: the variant's raw PRNG key (``jax.random.PRNGKey``: two uint32 words).
    """
    words = jax.random.key_data(key) if jnp.issubdtype(key.dtype, jax.dtypes.prng_key) else key
    k0, k1 = words[0], words[1]
    counter = jnp.asarray(k).astype(jnp.uint32) * _GOLDEN + _word(stream * int(_STREAM))
    base = _materialised(triple32(k1 ^ triple32(k0 + counter)))
    # float32 holds 24 bits: more would round the largest draws up to 1 (erfinv(1) = inf)
    bits, scale = (32, 2.0**-32) if jnp.dtype(dtype) == jnp.float64 else (24, 2.0**-24)
    out = []
    for i in range(n):
        h = triple32(base + _word((i + 1) * int(_GOLDEN))) >> np.uint32(32 - bits)
        out.append((h.astype(dtype) + 0.5) * scale)
    return out


def normals(key, k, stream: int, n: int, dtype) -> list:
    """n standard normal draws of sample k for ``stream`` (see :func:`uniforms`), by the
    Box-Muller transform of pairs of uniforms: exact Gaussian pairs, and ~2x cheaper here
    than the inverse error function (a logarithm, a square root and :func:`sincos` per
    pair against a logarithm and two polynomials per draw)."""
    u = uniforms(key, k, stream, n + n % 2, dtype)
    out = []
    for i in range(0, len(u), 2):
        radius = jnp.sqrt(-2.0 * jnp.log(u[i]))
        sin, cos = sincos(u[i + 1] * jnp.asarray(2.0 * np.pi, dtype))
        out += [radius * cos, radius * sin]
    # once: each draw is read where its noisy value is, and XLA would copy the whole chain
    # (hashes, logarithm, sine) into every consumer's loop (benchmarks/README.md, item 26)
    return [once(z) for z in out[:n]]
