"""jaxquad: batch simulation of a quadrotor under super-twisting sliding-mode control.

The public API re-exported here; see the README for a tour. Each name is imported on first
use (PEP 562), so that ``import jaxquad.cli`` does not pay for jax before the command line
can handle a Ctrl-C (:mod:`jaxquad.interrupt`).
"""

from __future__ import annotations

import importlib

#: Where each public name lives.
_EXPORTS = {
    "ConfigError": "jaxquad.errors",
    "float64": "jaxquad._xla.precision",
    "enable_compilation_cache": "jaxquad._xla.cache",
    "ChannelGains": "jaxquad.physics.params",
    "Gains": "jaxquad.physics.params",
    "Model": "jaxquad.physics.vehicle",
    "Params": "jaxquad.physics.params",
    "Plant": "jaxquad.physics.vehicle",
    "RefParams": "jaxquad.physics.params",
    "canonical_key": "jaxquad.physics.param_keys",
    "VEHICLES": "jaxquad.physics.presets",
    "vehicle_params": "jaxquad.physics.presets",
    "validate": "jaxquad.physics.params",
    "with_values": "jaxquad.physics.param_keys",
    "Result": "jaxquad.sim.result",
    "Trajectory": "jaxquad.sim.result",
    "rollout": "jaxquad.sim.closed_loop",
    "simulate": "jaxquad.sim.batch",
    "simulate_batch": "jaxquad.sim.batch",
    "Settings": "jaxquad.sim.settings",
    "Channels": "jaxquad.physics.state",
    "Input": "jaxquad.physics.state",
    "Rotors": "jaxquad.physics.state",
    "State": "jaxquad.physics.state",
}

__all__ = list(_EXPORTS)


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module 'jaxquad' has no attribute {name!r}")
    value = getattr(importlib.import_module(_EXPORTS[name]), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS))
