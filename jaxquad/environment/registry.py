"""The environment of a run, chosen from its static settings."""

from __future__ import annotations

from jaxquad.environment.disturbance import WaveDisturbance


def make_environment(settings):
    """The environment of a run: the constant + sinusoid disturbance when
    ``settings.disturbance``, else None (still air, no external forces: the default loop
    compiles without them)."""
    return WaveDisturbance() if settings.disturbance else None
