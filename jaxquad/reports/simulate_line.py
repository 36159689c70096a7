"""The ``jaxquad simulate`` line that flies one resolved run again, alone.

Every report that names a run (a sweep's replays, a falsifier's worst case, a comparison's
flight, a tuning's gains) prints the line :func:`simulate_line` builds from what actually
flew: the settings and the full parameter tree, never the spec's text. The vehicle preset is
``--vehicle`` and every leaf that differs from that preset is a ``--set`` (so a gains file,
``[fixed]`` values and the varied ones are all in it), every settings choice is its flag, and
a run with random parts (noise, turbulence) names its ``--seed`` and ``--variant``. Only
flags and keys that exist are used; a setting that no flag reaches is refused, not dropped.
"""

from __future__ import annotations

import dataclasses

import jax
import numpy as np

from jaxquad.physics.param_base import dotted, public_name
from jaxquad.physics.params import Params
from jaxquad.physics.presets import DEFAULT_VEHICLE, vehicle_params
from jaxquad.references.gust_rejection import GUST_REFERENCES
from jaxquad.references.registry import POSITION_REFERENCES
from jaxquad.sim.convergence import TOLERANCE
from jaxquad.sim.features import FEATURES, with_features
from jaxquad.sim.settings import Settings

#: Settings a replay need not carry: recording, speed and gradient options (they change no
#: index), the parts :func:`with_features` switches on from the parameters, and the delay
#: line's length (any length at least the largest latency gives the same flight).
_NOT_RESULTS = {
    "record_every",
    "unroll",
    "checkpoint_every",
    "truncate_gradient",
    "stability",
    "stability_q",
    "guard_nonfinite",
    "latency_buffer",
    "law",
    "rotor_limit",  # with_features turns it on from plant.w_max, as the parts of FEATURES
    *FEATURES,
}
#: Settings with a flag of their own in ``jaxquad simulate``.
_FLAGGED = {
    "T",
    "dt",
    "dt_ctrl",
    "controller",
    "reference",
    "aero_moment",
    "x64",
    "yaw",
    "start",
    "position_tolerance",
    "recovery_band",
    "rates",
    "outer",
}


def simulate_line(
    settings: Settings,
    params: Params,
    vehicle: str = DEFAULT_VEHICLE,
    tolerance: float = TOLERANCE,
    seed: int = 0,
    variant: int = 0,
) -> str:
    """The command line that flies ``params`` under ``settings`` again, judged at
    ``tolerance`` (and the settings' position tolerance and recovery band), so that its
    indices and exit status are the run's.

    Args:
        settings: the run's settings (a sweep's :meth:`~jaxquad.spec.sweep.SweepSpec.settings_for`
            its static axes). params: one vehicle's full parameter tree, as flown (scalar
            leaves). vehicle: the preset the tree started from (``--vehicle``; the leaves
            that differ from it become ``--set``). seed, variant: the run's random stream
            (``fold_in(PRNGKey(seed), variant)``), given when the run draws random numbers.

    Raises:
        ValueError: a setting that changes the flight differs from the default and no flag
            of ``jaxquad simulate`` sets it (a replay without it would fly another run).
    """
    _check_flaggable(settings)
    run = with_features(params, settings)
    defaults = Settings()
    position = settings.reference in POSITION_REFERENCES
    parts = ["jaxquad simulate"]
    if vehicle != DEFAULT_VEHICLE:
        parts.append(f"--vehicle {vehicle}")
    parts += [
        f"--controller {settings.controller}",
        f"--reference {settings.reference}",
        f"--T {settings.T:g}",
        f"--dt {settings.dt:g}",
    ]
    if settings.dt_ctrl is not None and settings.dt_ctrl != settings.dt:
        parts.append(f"--dt-ctrl {settings.dt_ctrl:g}")
    for name in ("aero_moment", "rates", *(("outer", "yaw", "start") if position else ())):
        if getattr(settings, name) != getattr(defaults, name):
            parts.append(f"--{name.replace('_', '-')} {getattr(settings, name)}")
    if settings.x64:
        parts.append("--x64")
    parts.append(f"--tolerance {tolerance:g}")
    if position:
        parts.append(f"--position-tolerance {settings.position_tolerance:g}")
    if settings.reference in GUST_REFERENCES:
        parts.append(f"--recovery-band {settings.recovery_band:g}")
    if run.noise or run.turbulence:
        parts.append(f"--seed {int(seed)} --variant {int(variant)}")
    parts += [f"--set {key}={value!r}" for key, value in changed_from(params, vehicle)]
    return " ".join(parts)


def changed_from(params: Params, vehicle: str = DEFAULT_VEHICLE) -> list[tuple[str, float]]:
    """``[(public dotted key, value)]`` of every leaf of ``params`` that differs from the
    preset ``vehicle``'s, in the tree's order (values as Python floats)."""
    preset = dict(_leaves(vehicle_params(vehicle)))
    out = []
    for key, value in _leaves(params):
        if np.size(value) != 1:
            raise ValueError(f"{public_name(key)}: {np.shape(value)} values; one vehicle only")
        v = float(np.asarray(value).reshape(()))
        if key not in preset or v != float(np.asarray(preset[key]).reshape(())):
            out.append((public_name(key), v))
    return out


def _leaves(params: Params):
    return [(dotted(p), leaf) for p, leaf in jax.tree_util.tree_flatten_with_path(params)[0]]


def _check_flaggable(settings: Settings) -> None:
    defaults = dataclasses.asdict(Settings())
    for name, value in dataclasses.asdict(settings).items():
        if name in _NOT_RESULTS or name in _FLAGGED:
            continue
        if value != defaults[name]:
            raise ValueError(
                f"settings.{name} = {value!r} has no flag in `jaxquad simulate`: no command "
                "line replays this run"
            )
