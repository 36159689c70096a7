"""Which optional parts of the loop a run needs, and the checks that need both the
parameters and the horizon.

The loop's optional parts (disturbance, noise, wind, realistic sensing, actuator faults,
payload, aerodynamics, and the outer loops' thrust-limit check where a rotor limit is finite)
are static :class:`~jaxquad.sim.settings.Settings` flags, so the default loop
compiles without them. :func:`with_features` turns on those the (concrete) parameters use;
:func:`features_for_keys` those a tuner or falsifier will vary. :func:`check_horizon`
refuses times and latencies that do not fit the run, before anything is compiled.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from jaxquad.errors import ConfigError
from jaxquad.physics.param_base import public_name
from jaxquad.physics.params import PARTS, Params
from jaxquad.physics.state import CHANNELS
from jaxquad.sensing.sensor_params import channel_latencies, max_latency
from jaxquad.sim.settings import Settings

#: Settings flag -> (does a parameter tree use it, the key prefixes that belong to it), from
#: each optional part's features (:data:`jaxquad.physics.params.PARTS`), in the tree's order.
FEATURES = {f.flag: (f.uses, f.prefixes) for part in PARTS for f in part.features}


def with_features(params: Params, settings: Settings) -> Settings:
    """``settings`` with every optional part the parameters use turned on (never off), and
    the delay line long enough for the largest latency of any variant."""
    on = {name: True for name, (uses, _) in FEATURES.items() if uses(params)}
    if np.isfinite(np.asarray(params.plant.w_max)).any():
        on["rotor_limit"] = True
    buffer = max(settings.latency_buffer, max_latency(params))
    changes = {k: v for k, v in on.items() if not getattr(settings, k)}
    if buffer != settings.latency_buffer:
        changes["latency_buffer"] = buffer
    return dataclasses.replace(settings, **changes) if changes else settings


def features_for_keys(keys, settings: Settings, latency: int = 0) -> Settings:
    """``settings`` with the parts on whose leaves ``keys`` (canonical dotted keys) vary;
    ``latency``: the largest latency the varied values may take [control samples]."""
    changes = {
        name: True
        for name, (_, prefixes) in FEATURES.items()
        if not getattr(settings, name) and any(k.startswith(prefixes) for k in keys)
    }
    if not settings.rotor_limit and "plant.w_max" in keys:
        changes["rotor_limit"] = True
    if latency > settings.latency_buffer:
        changes["latency_buffer"] = int(latency)
    return dataclasses.replace(settings, **changes) if changes else settings


def check_horizon(params: Params, settings: Settings) -> None:
    """Refuse (ConfigError naming the key and the allowed range) what the horizon rules
    out: a fault or payload time outside [0, T] (when the fault or payload is on), a gust
    that starts after T, and a latency of the whole run or longer (concrete values)."""
    T = settings.T
    checks = []
    active_fault = np.asarray(params.fault.fraction) != 1
    checks.append(("fault.t", params.fault.t, active_fault))
    q = params.payload
    active_payload = functools.reduce(
        np.logical_or, [np.asarray(v) != 0 for v in (q.m, q.Ixx, q.Iyy, q.Izz)]
    )
    checks.append(("payload.t", q.t, active_payload))
    for axis in "xyz":
        g = getattr(params.wind.gust, axis)
        checks.append((f"wind.gust.{axis}.start", g.start, np.asarray(g.amp) != 0))
    for key, values, active in checks:
        # a scalar time may meet batched values that switch it on, and the other way round
        values, active = (
            np.ravel(a) for a in np.broadcast_arrays(np.asarray(values, float), active)
        )
        bad = active & ((values < 0) | (values > T))
        if bad.any():
            i = int(np.argmax(bad))
            where = f" (variant {i})" if values.size > 1 else ""
            raise ConfigError(
                key,
                f"value {float(values[i])!r}{where} is out of range; allowed: in [0, T = {T:g}] s",
            )
    for ch, total in zip(CHANNELS, channel_latencies(params.sensor)):
        lat = np.ravel(np.asarray(total, float))
        if (lat >= settings.n_ctrl).any():
            i = int(np.argmax(lat >= settings.n_ctrl))
            own = np.any(np.asarray(getattr(params.sensor, ch).latency) != 0)
            raise ConfigError(
                public_name(f"sensor.{ch}.latency" if own else "sensor.latency"),
                f"value {float(lat[i])!r} (the channel's total latency) is out of range; "
                f"allowed: 0 .. {settings.n_ctrl - 1} control samples (shorter than the "
                f"horizon T/dt_ctrl = {settings.n_ctrl})",
            )
