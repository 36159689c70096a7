"""Jitted closures kept by what they compute, so that building the same one again reuses its
compiled program (:func:`kept`)."""

from __future__ import annotations

#: Jitted functions by their key, most recent last.
_COMPILED: dict = {}
_COMPILED_KEEP = 16


def kept(key, build):
    """The jitted function stored under ``key``, built by ``build()`` when it is not among
    the last :data:`_COMPILED_KEEP` used. A closure built anew (a tuning objective, falsify's
    surrogate gradient) is a new function to jit, compiled again (~7 s on 2 cores) however
    often the same one is built; ``key`` names what it computes, so equal keys share one."""
    hit = _COMPILED.pop(key, None)
    _COMPILED[key] = hit = build() if hit is None else hit  # most recent last
    while len(_COMPILED) > _COMPILED_KEEP:
        _COMPILED.pop(next(iter(_COMPILED)))
    return hit
