"""The parameters of what the controller sees: the Gaussian measurement noise
(``Params.noise``) and the realistic sensor (``Params.sensor``), their allowed ranges, the
keys' descriptions, each channel's latency and when a run needs either.

The plug-ins themselves are :mod:`jaxquad.sensing.noise` and :mod:`jaxquad.sensing.realistic`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from jaxquad.physics.param_base import (
    FINITE,
    NON_NEGATIVE,
    POSITIVE,
    Feature,
    Part,
    Range,
    differs,
    non_negative,
    pytree,
    whole,
)
from jaxquad.physics.state import CHANNELS, STATE_FIELDS, STATE_UNITS, State


@pytree
@dataclass(frozen=True)
class SensorChannel:
    """How one channel's output y and its rate dy are measured (:mod:`jaxquad.sensing.realistic`).

    Units: those of the channel (z: m and m/s; angles: rad and rad/s).

    Attributes:
        latency: transport delay in whole control samples, in [0, Settings.latency_buffer].
        period: the sensor's sample period in whole control samples (>= 1): a new reading
            every ``period`` samples, held in between.
        bias, rate_bias: constant offsets of y and dy.
        quant, rate_quant: quantisation steps of y and dy (0: none).
        tau_diff: time constant [s] of the filtered-difference differentiator that estimates
            dy from the measured y when ``Settings.rates = "differentiator"``.
    Gaussian noise is ``noise.<state>`` (added before quantisation).
    """

    latency: Any = 0.0
    period: Any = 1.0
    bias: Any = 0.0
    rate_bias: Any = 0.0
    quant: Any = 0.0
    rate_quant: Any = 0.0
    tau_diff: Any = 0.01


@pytree
@dataclass(frozen=True)
class Sensors:
    """One :class:`SensorChannel` per controlled channel z, phi, theta, psi, and ``latency``
    [whole control samples]: a transport delay common to every channel, added to each
    channel's own (one leaf to sweep "the sensor delay")."""

    latency: Any = 0.0
    z: SensorChannel = field(default_factory=SensorChannel)
    phi: SensorChannel = field(default_factory=SensorChannel)
    theta: SensorChannel = field(default_factory=SensorChannel)
    psi: SensorChannel = field(default_factory=SensorChannel)


def uses_noise(params) -> bool:
    """True when any measurement-noise standard deviation is non-zero (concrete values)."""
    return any(np.any(np.asarray(v) != 0) for v in params.noise)


def uses_sensing(params) -> bool:
    """True when the sensor differs from the ideal sensor (concrete values)."""
    return differs(params.sensor, Sensors())


def channel_latencies(sensor: Sensors) -> list:
    """Each channel's total latency [control samples]: the common plus its own."""
    return [sensor.latency + getattr(sensor, ch).latency for ch in CHANNELS]


def max_latency(params) -> int:
    """The largest total latency of any channel and variant [control samples] (concrete)."""
    lat = [np.asarray(v, float) for v in channel_latencies(params.sensor)]
    return int(max(np.max(v) for v in lat))


def describe_noise(names: list[str]) -> tuple[str, str]:
    """(unit, meaning) of ``noise.<state>``."""
    (last,) = names
    return STATE_UNITS[last], f"std of the measurement noise on {last}"


_LATENCY = Range(lambda v: (v >= 0) & whole(v), "a whole number of samples >= 0")
_CHANNEL_RANGES = {
    "latency": _LATENCY,
    "period": Range(lambda v: (v >= 1) & whole(v), "a whole number of samples >= 1"),
    "bias": FINITE,
    "rate_bias": FINITE,
    "quant": Range(non_negative, ">= 0 (0: none)"),
    "rate_quant": Range(non_negative, ">= 0 (0: none)"),
    "tau_diff": POSITIVE,
}
_CHANNEL_KEYS = {
    "latency": ("samples", "transport delay of the measurement [control samples]"),
    "period": ("samples", "sensor sample period (new reading every n control samples)"),
    "bias": ("channel units", "constant offset of the measured output"),
    "rate_bias": ("channel units/s", "constant offset of the measured rate"),
    "quant": ("channel units", "quantisation step of the measured output (0: none)"),
    "rate_quant": ("channel units/s", "quantisation step of the measured rate (0: none)"),
    "tau_diff": ("s", "time constant of the rate differentiator (rates = differentiator)"),
}


def describe_sensor(names: list[str]) -> tuple[str, str]:
    """(unit, meaning) of ``sensor.latency`` or ``sensor.<channel>.<name>``."""
    if names == ["latency"]:
        return "samples", "transport delay common to every channel, added to each one's own"
    channel, last = names
    unit, meaning = _CHANNEL_KEYS[last]
    return unit, f"{channel} channel: {meaning}"


NOISE = Part(
    field="noise",
    cls=State,
    # the std of each component's noise (the same names as the state, other ranges)
    ranges={name: NON_NEGATIVE for name in STATE_FIELDS},
    features=(Feature("noise", uses_noise, ("noise.",)),),
    describe=describe_noise,
)
SENSOR = Part(
    field="sensor",
    cls=Sensors,
    ranges={
        "latency": _LATENCY,
        **{f"{ch}.{name}": rng for ch in CHANNELS for name, rng in _CHANNEL_RANGES.items()},
    },
    features=(Feature("sensing", uses_sensing, ("sensor.",)),),
    describe=describe_sensor,
)
