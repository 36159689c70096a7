"""The environment of a run, chosen from its static settings."""

from __future__ import annotations

from jaxquad.environment.combined import Combined
from jaxquad.environment.disturbance import WaveDisturbance
from jaxquad.environment.wind import Wind


def make_environment(settings):
    """The environment of a run: the constant + sinusoid disturbance when
    ``settings.disturbance``, the wind when ``settings.wind``, both together when both are
    on, else None (still air, no external forces: the default loop compiles without them)."""
    parts = []
    if settings.disturbance:
        parts.append(WaveDisturbance())
    if settings.wind:
        parts.append(Wind(settings.dt_ctrl, settings.turbulence))
    if not parts:
        return None
    return parts[0] if len(parts) == 1 else Combined(tuple(parts))
