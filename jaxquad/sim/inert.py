"""Which keys can change what a run records: decided from the traced loop itself.

:func:`live_leaves` traces one vehicle's rollout (``jax.make_jaxpr``: no compilation) under
the run's settings, with every optional part the keys switch on, and lets jax's dead-code
elimination (``partial_eval.dce_jaxpr``, which follows scans and conditionals) say which
parameter leaves any output of the :class:`~jaxquad.sim.result.Result` depends on. A leaf
that no output depends on is *inert*: no value of it can change an index, a final error, a
failure or any other recorded number. The failure checks of SPEC 8 are left out of the
trace: they read the whole state, so a drift on an untracked axis (x, y under an angle
reference) would otherwise count as live through the 1000 m distance bound alone.

Every controller, sensor and environment is covered without a table of what reads what; the
hand-kept checks of gains and references remain for their more specific messages.
"""

from __future__ import annotations

import dataclasses
import functools

import jax

from jaxquad.errors import ConfigError
from jaxquad.physics.param_base import leaf_paths, public_name
from jaxquad.physics.params import Params
from jaxquad.sim.settings import Settings


@functools.lru_cache(maxsize=64)
def _live(settings: Settings) -> frozenset[str]:
    from jax.interpreters import partial_eval as pe

    from jaxquad._xla.precision import float64
    from jaxquad.sim.batch import variant_keys
    from jaxquad.sim.closed_loop import rollout

    cfg = dataclasses.replace(
        settings, record_every=0, failure_checks=False, guard_nonfinite=False, smooth=False
    )
    params = Params()
    with float64(cfg.x64):
        key = variant_keys(0, [0])[0]
        closed, shape = jax.make_jaxpr(lambda p: rollout(p, cfg, key), return_shape=True)(params)
    # every output but the final state, which no table, JSON or report shows
    recorded = [
        not (path and getattr(path[0], "name", None) == "final_state")
        for path, _ in jax.tree_util.tree_flatten_with_path(shape)[0]
    ]
    _, used = pe.dce_jaxpr(closed.jaxpr, recorded, instantiate=False)
    return frozenset(p for p, u in zip(leaf_paths(params), used) if u)


def live_leaves(settings: Settings) -> frozenset[str]:
    """Canonical dotted paths of the leaves some recorded output of a run under
    ``settings`` depends on (cached per settings: one trace, well under a second)."""
    return _live(settings)


def inert_keys(keys, settings_list) -> list[str]:
    """The canonical keys among ``keys`` that no run under any of ``settings_list`` (one
    per value of a study's static axes) records anything of, at any value, in the order
    given. Each key is judged with its own optional part switched on
    (:func:`own_part`), so a key set to the value that switches its part off (a latency
    of 0, a noise or gust amplitude of 0, a payload of 0 kg) is not inert for that: other
    values of it act."""
    out = []
    for k in keys:
        live = frozenset().union(*(live_leaves(own_part(k, s)) for s in settings_list))
        if k not in live:
            out.append(k)
    return out


def own_part(key: str, settings: Settings) -> Settings:
    """``settings`` with the optional part ``key`` belongs to switched on (a latency key
    with a delay line of one sample, so the line exists to be read)."""
    from jaxquad.sim.features import features_for_keys

    return features_for_keys([key], settings, latency=1 if key.endswith("latency") else 0)


def describe(settings_list) -> str:
    """The runs' reference, controllers and enabled parts, for a message."""
    from jaxquad.sim.features import FEATURES

    s = settings_list[0]
    controllers = sorted({x.controller for x in settings_list})
    parts = [f for f in FEATURES if any(getattr(x, f) for x in settings_list)]
    text = f"reference {s.reference!r}, controller {', '.join(map(repr, controllers))}"
    return text + (f", parts on: {', '.join(parts)}" if parts else "")


#: Keys that act on the horizontal motion only (x, y drag and wind, horizontal pushes).
_HORIZONTAL = ("plant.k1", "plant.k2", "aero.c_Dx", "aero.c_Dy", "wind.", "disturbance.fx",
               "disturbance.fy")  # fmt: skip


def reason(key: str, settings_list) -> str:
    """Why ``key`` (canonical) cannot change what the runs record, in words of its own."""
    from jaxquad.references.registry import POSITION_REFERENCES

    angle = settings_list[0].reference not in POSITION_REFERENCES
    if angle and key.startswith(_HORIZONTAL):
        return (
            "it acts on the horizontal motion (x, y) only, which an angle reference does not "
            "track or record"
        )
    return (
        "no recorded output depends on it at any value, with its part switched on (found "
        "from the traced loop)"
    )


def message(settings_list, allow: str = "--allow-inert", key: str | None = None) -> str:
    """Why a key is refused as inert (after its name): ``key``'s own reason (:func:`reason`)."""
    why = reason(key, settings_list) if key else "nothing the run records depends on it"
    return (
        f"does not affect any recorded output with {describe(settings_list)}: {why}; "
        f"allowed: keys the run reads, or {allow} to run anyway"
    )


def check_inert(keys, settings_list, allow: str = "--allow-inert") -> None:
    """Refuse the first inert key of ``keys`` (canonical) with one line naming it and why
    (``allow``: how the caller's user runs it anyway)."""
    inert = inert_keys(keys, settings_list)
    if inert:
        raise ConfigError(public_name(inert[0]), message(settings_list, allow, inert[0]))


__all__ = ["check_inert", "describe", "inert_keys", "live_leaves", "message", "own_part", "reason"]
