"""What a closed loop is made of: the static composition of its parts, and its carry.

:class:`Loop` names the plug-ins of one run (built from its :class:`~jaxquad.sim.settings.Settings`
by :func:`make_loop`): the controller (:mod:`jaxquad.control`), the reference strategy
(:mod:`jaxquad.references`), the sensor (:mod:`jaxquad.sensing`) and the environment
(:mod:`jaxquad.environment`). Each is a frozen dataclass, so the loop is hashable and compiled
once per combination; the stages of :mod:`jaxquad.sim.stages` call only their interface
methods. :class:`Carry` is everything the scan carries for one vehicle.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from jaxquad.control.registry import make_controller
from jaxquad.environment.registry import make_environment
from jaxquad.metrics import indices as ix
from jaxquad.physics.params import Params
from jaxquad.physics.state import Channels, Rotors, State
from jaxquad.references.registry import make_references
from jaxquad.sensing.registry import make_sensor
from jaxquad.sim.failure import Status, alive_status
from jaxquad.sim.settings import Settings
from jaxquad.stability import a_posteriori as stability


@dataclass(frozen=True)
class Loop:
    """The parts of one closed loop (static).

    Attributes:
        settings: the run's static settings.
        controller: :mod:`jaxquad.control.base` interface (``Settings.controller``).
        references: :mod:`jaxquad.references.base` strategy (``Settings.reference``).
        sensor: :mod:`jaxquad.sensing.base` interface (``Settings.noise``).
        environment: :mod:`jaxquad.environment.base` interface, or None for still air
            without external forces (``Settings.disturbance``).
    """

    settings: Settings
    controller: Any
    references: Any
    sensor: Any
    environment: Any


def make_loop(settings: Settings) -> Loop:
    """The loop of a run, every part chosen from its settings' registries."""
    return Loop(
        settings=settings,
        controller=make_controller(settings.controller, settings.aero_moment),
        references=make_references(settings),
        sensor=make_sensor(settings),
        environment=make_environment(settings),
    )


class Carry(NamedTuple):
    """Everything the scan carries for one vehicle (all scalar leaves)."""

    s: State  # plant state
    controller: Any  # the controller's state (super-twisting: the integral terms w)
    rotors: Rotors  # actual rotor speeds [rad/s]
    Wr: Any  # residual rotor speed of the last interval [rad/s]
    acc: Channels  # a ChannelAccumulator per channel
    peak_w: Any  # peak rotor speed [rad/s]
    status: Status
    stab: Channels | None = None  # a-posteriori extrema of (3.4), if settings.stability
    refs: Any = ()  # the reference strategy's carry (position: command filter, x/y indices)
    sensor: Any = ()  # the sensor's state
    env: Any = ()  # the environment's state


def freeze(alive, new, old):
    """``new`` where alive, else ``old``, leaf by leaf."""
    return jax.tree.map(lambda a, b: jnp.where(alive, a, b), new, old)


def init_carry(params: Params, dtype, loop: Loop, key=None) -> Carry:
    """The carry at t = 0; motors start at the model's hover speed (Wr = 0), which matters
    only with a motor lag."""
    cfg = loop.settings
    m = params.model
    hover = jnp.sqrt(m.m * m.g / (4.0 * m.b)).astype(dtype)
    acc = ix.init_channel(dtype)
    s0 = jax.tree.map(lambda v: jnp.asarray(v, dtype), params.init)
    env = loop.environment
    return Carry(
        s=loop.references.initial_state(s0, params),
        refs=loop.references.init(params, dtype),
        controller=loop.controller.init(params, dtype),
        rotors=Rotors(hover, hover, hover, hover),
        Wr=jnp.zeros((), dtype),
        acc=Channels(acc, acc, acc, acc),
        peak_w=jnp.zeros((), dtype),
        status=alive_status(dtype, cfg.guard_nonfinite),
        stab=Channels(*([stability.init_accumulator(dtype)] * 4)) if cfg.stability else None,
        sensor=loop.sensor.init(params, dtype),
        env=() if env is None else env.init(params, key, dtype),
    )
