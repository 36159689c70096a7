"""jaxquad: batch simulation of a quadrotor under super-twisting sliding-mode control.

The public API re-exported here; see the README for a tour.
"""

from .errors import ConfigError
from .params import (ChannelGains, Gains, Model, Params, Plant, RefParams, canonical_key,
                     validate, with_values)
from .closed_loop import Result, Trajectory, rollout, simulate, simulate_batch
from .settings import Settings
from .state import Channels, Input, Rotors, State

__all__ = ["ConfigError", "ChannelGains", "Gains", "Model", "Params", "Plant", "RefParams",
           "canonical_key", "validate", "with_values", "Result", "Trajectory", "rollout",
           "simulate", "simulate_batch", "Settings", "Channels", "Input", "Rotors", "State"]
