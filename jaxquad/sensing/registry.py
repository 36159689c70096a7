"""The sensor model of a run, chosen from its static settings."""

from __future__ import annotations

from jaxquad.sensing.base import PerfectSensor
from jaxquad.sensing.noise import GaussianNoise


def make_sensor(settings):
    """The sensor of a run: Gaussian noise when ``settings.noise``, else perfect sensing
    (static, so the default loop compiles without the noise code)."""
    return GaussianNoise() if settings.noise else PerfectSensor()
