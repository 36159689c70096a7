"""``gains.toml``: every gain a controller reads, per channel, as ``jaxquad tune`` writes it
and ``jaxquad simulate --gains`` and sweep specs' ``gains_file`` read it."""

from __future__ import annotations

import json
import math

import numpy as np

from jaxquad.control.registry import gain_names
from jaxquad.physics.param_keys import canonical_key, get
from jaxquad.physics.params import Params
from jaxquad.physics.state import CHANNELS


def write_gains_toml(
    keys: list,
    gains: np.ndarray,
    path: str,
    base: Params | None = None,
    tuned_for: dict | None = None,
    controller: str | None = None,
) -> None:
    """Every gain the controller reads, per channel (tuned values, the rest from ``base``),
    and the tuned outer-loop gains (``outer.*`` keys) as an ``[outer]`` table: the file
    ``jaxquad simulate --gains`` and sweep specs' ``gains_file`` read.

    Args:
        keys: canonical dotted keys of the tuned gains (``gains.z.lam``, ...); gains: their
            values, in the same order. path: the file written. base: parameters holding
            every gain not tuned (default :class:`Params`).
        tuned_for: what they were tuned for (controller, reference, spec), written as a
            ``[tuned_for]`` table.
        controller: the controller whose gains are written (its registry ``GAINS``, and
            nothing else: a file that sets gains its controller does not read is refused
            where it is used); default ``tuned_for["controller"]``, else st-equivalent.
    """
    base = Params() if base is None else base
    if controller is None:
        controller = (tuned_for or {}).get("controller", "st-equivalent")
    names = gain_names(controller)
    values = dict(zip(keys, gains))
    outer = {k: float(v) for k, v in values.items() if k.startswith("outer.")}
    values = {k: v for k, v in values.items() if not k.startswith("outer.")}
    read = {canonical_key(f"gains.z.{n}").split(".")[-1] for n in names}
    stray = sorted(k for k in values if k.split(".")[-1] not in read)
    if stray:
        raise ValueError(f"{controller!r} does not read the tuned gains {stray}")
    lines = [
        "# Gains written by `jaxquad tune`; read by `jaxquad simulate --gains FILE` and",
        "# by sweep specs (gains_file = ...).",
        "",
    ]
    if tuned_for:
        lines.append("[tuned_for]")
        lines += [f"{k} = {json.dumps(str(v))}" for k, v in tuned_for.items()]
        lines.append("")
    for ch in CHANNELS:
        lines.append(f"[{ch}]")
        for name in names:
            key = canonical_key(f"gains.{ch}.{name}")
            v = float(values.get(key, get(base, key)))
            lines.append(f"{name} = {'inf' if math.isinf(v) else repr(v)}")
        lines.append("")
    if outer:  # the tuned outer-loop gains (x, y tuned): outer.kp_xy -> [outer] kp_xy
        lines.append("[outer]")
        lines += [f"{k.split('.', 1)[1]} = {v!r}" for k, v in outer.items()]
        lines.append("")
    with open(path, "w") as fh:
        fh.write("\n".join(lines))
