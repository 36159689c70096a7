"""Monte Carlo fields of a spec (``[montecarlo.fields]``): the distributions, their inverse
CDFs, and the check that a distribution cannot produce a value the parameter tree refuses."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from jaxquad import portable
from jaxquad.errors import ConfigError
from jaxquad.physics.param_keys import get, with_values
from jaxquad.physics.params import Params, validate
from jaxquad.spec.values import is_number, spec_error

DISTRIBUTIONS = {  # name -> required parameters
    "uniform": ("low", "high"),
    "normal": ("mean", "std"),
    "lognormal": ("median", "sigma"),
    "truncnormal": ("mean", "std", "low", "high"),
}


@dataclass(frozen=True)
class Distribution:
    """One Monte Carlo field: a distribution, its parameters, and whether it is relative
    (``relative = True``: a factor on the field's base value, in the field's units otherwise)."""

    key: str
    dist: str
    args: dict
    relative: bool = False

    def support(self) -> tuple[float, float]:
        """Smallest interval holding every value the distribution can produce (in factors)."""
        a = self.args
        if self.dist in ("uniform", "truncnormal"):
            return float(a["low"]), float(a["high"])
        if self.dist == "lognormal":
            return 0.0, math.inf  # exclusive at 0
        return -math.inf, math.inf

    def ppf(self, u: np.ndarray) -> np.ndarray:
        """Map uniform samples u in (0, 1) to this distribution (inverse CDF); same shape."""
        from scipy import stats

        a = self.args
        if self.dist == "uniform":
            return a["low"] + u * (a["high"] - a["low"])
        if self.dist == "normal":
            return stats.norm.ppf(u, loc=a["mean"], scale=a["std"])
        if self.dist == "lognormal":
            return a["median"] * portable.exp(a["sigma"] * stats.norm.ppf(u))
        lo, hi = (a["low"] - a["mean"]) / a["std"], (a["high"] - a["mean"]) / a["std"]
        return a["mean"] + a["std"] * portable.truncnorm_ppf(u, lo, hi)


def parse_distribution(
    key: str, entry: Any, where: str, path: str, base: Params, dtype=np.float64
) -> Distribution:
    """The distribution of the field ``key`` (canonical) from its spec table ``entry``, e.g.
    ``{ dist = "uniform", low = 0.7, high = 1.3, relative = true }``; ``where`` names it in
    errors; ``dtype``: the run's (a bounded support's ends must be normal numbers in it)."""
    args = _distribution_args(entry, where, path)
    d = Distribution(key, entry["dist"], args, bool(entry.get("relative", False)))
    _check_support(d, where, path, base, dtype)
    return d


def _distribution_args(entry: Any, where: str, path: str) -> dict:
    """The parameters of ``entry``'s distribution, as floats, each checked."""
    if not isinstance(entry, dict) or "dist" not in entry:
        raise spec_error(path, where, "must be a table with dist = " + " | ".join(DISTRIBUTIONS))
    dist = entry["dist"]
    if not isinstance(dist, str) or dist not in DISTRIBUTIONS:
        raise spec_error(path, where, f"unknown dist {dist!r}; allowed: {', '.join(DISTRIBUTIONS)}")
    need = DISTRIBUTIONS[dist]
    extra = set(entry) - {"dist", "relative", *need}
    if extra:
        raise spec_error(
            path,
            where,
            f"unknown parameter {sorted(extra)[0]!r} for {dist}; "
            f"allowed: {', '.join(need)}, relative",
        )
    missing = [k for k in need if k not in entry]
    if missing:
        raise spec_error(path, where, f"{dist} needs {', '.join(need)}; missing {missing[0]}")
    for k in need:
        if not is_number(entry[k]):
            raise spec_error(path, where, f"{k} = {entry[k]!r} is not a number")
    if not isinstance(entry.get("relative", False), bool):
        raise spec_error(path, where, f"relative = {entry['relative']!r} is not a boolean")
    args = {k: float(entry[k]) for k in need}
    if any(not math.isfinite(v) for v in args.values()):
        raise spec_error(path, where, "distribution parameters must be finite")
    if dist in ("uniform", "truncnormal") and not args["low"] < args["high"]:
        raise spec_error(
            path, where, f"empty range: low = {args['low']} must be < high = {args['high']}"
        )
    for k in ("std", "sigma"):
        if k in args and args[k] <= 0:
            raise spec_error(path, where, f"{k} = {args[k]} must be > 0")
    if dist == "lognormal" and args["median"] <= 0:
        raise spec_error(path, where, f"median = {args['median']} must be > 0")
    return args


def _check_support(d: Distribution, where: str, path: str, base: Params, dtype) -> None:
    """Can the distribution produce an invalid value? Check its support's ends (and, for
    unbounded supports, a value far out): a normal on a positive field is refused."""
    scale = float(get(base, d.key)) if d.relative else 1.0
    lo, hi = d.support()
    probes = [v if math.isfinite(v) else math.copysign(1e30, v) for v in (lo, hi)]
    if d.dist == "lognormal":
        probes = [1e-300, 1e30]
    # the far probes of an unbounded support stand for "very small, very large", not for
    # values a run will see: they are checked in float64
    bounded = d.dist in ("uniform", "truncnormal")
    try:
        validate(
            with_values(base, {d.key: np.asarray(probes) * scale}),
            dtype if bounded else np.float64,
        )
    except ConfigError as exc:
        allowed = str(exc).split("allowed: ", 1)[-1]
        raise spec_error(
            path,
            where,
            f"{d.dist} can produce values in [{lo * scale:g}, {hi * scale:g}], "
            f"outside the allowed range ({allowed}); use a bounded "
            "distribution (uniform, truncnormal) or lognormal",
        ) from None
