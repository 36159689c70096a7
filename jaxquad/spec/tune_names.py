"""The names ``[tune]`` accepts: the gains of ``gains``, the channels of ``channels`` and
the outer-loop gains of ``outer_gains`` (:mod:`jaxquad.spec.tune_options` validates them)."""

from __future__ import annotations

import dataclasses

from jaxquad.physics.params import ChannelGains
from jaxquad.physics.state import CHANNELS

#: Public gain names of ``[tune] gains`` -> leaf names of ChannelGains: every gain but the
#: output limit u_max (tuned in log space, so it must be finite and positive; it is a design
#: limit, not a tuning knob). Which of them the chosen controller reads is checked with the
#: sweep's settings (:func:`parse_tune_spec`).
GAIN_NAMES = {
    ("lambda" if f.name == "lam" else f.name): f.name
    for f in dataclasses.fields(ChannelGains)
    if f.name != "u_max"
}


#: The channels ``[tune] channels`` may name: the inner loops' and the outer loop's x, y.
TUNED_CHANNELS = (*CHANNELS, "x", "y")
#: ``[tune] outer_gains`` names and the outer-loop leaves they tune (``outer.<leaf>``).
OUTER_GAIN_NAMES = {
    "kp": "kp_xy",
    "kd": "kd_xy",
    "ki": "ki_xy",
    "lambda": "lambda_xy",
    "alpha": "alpha_xy",
    "c": "c_xy",
}
#: The outer gains tuned by default, per outer loop.
DEFAULT_OUTER_GAINS = {"pd": ("kp", "kd"), "pid": ("kp", "kd", "ki"), "st": ("lambda", "alpha")}
