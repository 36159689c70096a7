"""The sensor model of a run, chosen from its static settings."""

from __future__ import annotations

from jaxquad.sensing.base import PerfectSensor
from jaxquad.sensing.noise import GaussianNoise
from jaxquad.sensing.realistic import RealisticSensor


def make_sensor(settings):
    """The sensor of a run: the realistic sensor (latency, hold, bias, quantisation, with the
    Gaussian noise when ``settings.noise``) when ``settings.sensing``; Gaussian noise alone
    when ``settings.noise``; else perfect sensing (static, so the default loop compiles
    without any of it)."""
    if settings.sensing:
        return RealisticSensor(
            latency_buffer=settings.latency_buffer,
            noise=settings.noise,
            differentiator=settings.rates == "differentiator",
            dt_ctrl=settings.dt_ctrl,
            position=settings.position,
        )
    return GaussianNoise() if settings.noise else PerfectSensor()
