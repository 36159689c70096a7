"""Float64 for the duration of a call, never process-wide.

JAX enables float64 with the ``jax_enable_x64`` flag; flipping it for the whole process, as a
side effect of one float64 run, would change the dtype of every later computation of the
user's (their notebook's float32 arrays become float64). Each jaxquad entry point that runs a
float64 computation does it inside :func:`float64` instead, and hands back host (numpy)
arrays: a float64 ``jax.Array`` used in a jnp operation outside the context is silently
truncated to float32, a numpy array is not.
"""

from __future__ import annotations

import contextlib

import jax
import numpy as np


@contextlib.contextmanager
def float64(enabled: bool = True):
    """Float64 support inside the ``with`` block when ``enabled`` (a no-op when it is not, or
    when the process already has it on)."""
    if enabled and not jax.config.jax_enable_x64:
        with jax.enable_x64(True):
            yield
    else:
        yield


def to_host(tree):
    """Every array leaf of ``tree`` as a numpy array (keeps float64 outside :func:`float64`)."""
    return jax.tree.map(np.asarray, tree)
