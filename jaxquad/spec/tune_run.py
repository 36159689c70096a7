"""What ``jaxquad tune``'s run flags change: ``--steps N`` (``[tune] steps``), ``--plants N``
(``[montecarlo] samples``: the training plants of every step, and of the baselines' training
objective), ``--method NAME`` (``[tune] method``) and ``--baselines none|cmaes|all`` (the
derivative-free searches of the held-out comparison); in Python the keyword arguments
``steps=``, ``plants=``, ``method=``, ``baselines=`` of
:func:`jaxquad.runs.tune.run_tuning`. :func:`run_flags` checks them before anything is
compiled (errors name the flag or the argument), :func:`apply_flags` gives the spec the run
tunes, and :meth:`RunFlags.identity` what they add to the folder's identity: only the
values that differ from the spec, so a run without flags (or with the spec's own values)
keeps the identity of the spec's run, and ``--steps 3`` is another run."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from jaxquad.errors import ConfigError
from jaxquad.spec.sections import MAX_SAMPLES
from jaxquad.spec.tune import TuneSpec
from jaxquad.spec.tune_options import MAX_STEPS, Method
from jaxquad.spec.values import shown

#: ``--baselines``: no derivative-free baseline (random search still runs), CMA-ES only
#: (same budget, 3x, 10x), or CMA-ES and TPE (the default, as before the flag).
BASELINE_CHOICES = ("none", "cmaes", "all")


@dataclass(frozen=True)
class RunFlags:
    """The checked flags: ``steps``, ``plants`` (None: the spec's), ``baselines``."""

    steps: int | None = None
    plants: int | None = None
    baselines: str = "all"
    method: Method | None = None

    def identity(self, spec: TuneSpec) -> dict:
        """The flags whose value differs from ``spec``'s (the identity's ``flags``)."""
        out = {}
        if self.steps is not None and self.steps != spec.options.steps:
            out["steps"] = self.steps
        if self.plants is not None and self.plants != spec.sweep.samples:
            out["plants"] = self.plants
        if self.method is not None and self.method != spec.options.method:
            out["method"] = self.method.value
        return out

    @property
    def digest_part(self):
        """What ``baselines`` adds to the identity's digest: True (all) and False (none), as
        the boolean ``baselines`` of earlier versions did; ``"cmaes"`` otherwise."""
        return {"all": True, "none": False}.get(self.baselines, self.baselines)


def _name(arg: str, cli: bool) -> str:
    return f"--{arg}" if cli else f"{arg}="


def _count(value, arg: str, cli: bool, high: int, what: str) -> int | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= high:
        raise ConfigError(
            _name(arg, cli),
            f"value {shown(value)} is out of range; allowed: integer 1 .. {high:_} ({what})",
        )
    return value


def run_flags(
    spec: TuneSpec, steps=None, plants=None, baselines="all", cli=False, method=None
) -> RunFlags:
    """The flags checked against ``spec`` (``cli``: errors name ``--steps``, else
    ``steps=``). ``baselines`` may also be a bool (True: ``"all"``, False: ``"none"``)."""
    steps = _count(steps, "steps", cli, MAX_STEPS, "iterations, overrides [tune] steps")
    plants = _count(
        plants,
        "plants",
        cli,
        MAX_SAMPLES,
        "training plants per step, overrides [montecarlo] samples",
    )
    if isinstance(baselines, bool):
        baselines = "all" if baselines else "none"
    if baselines not in BASELINE_CHOICES:
        raise ConfigError(
            _name("baselines", cli),
            f"value {shown(baselines)} is not allowed; allowed: {', '.join(BASELINE_CHOICES)}",
        )
    if method is not None:
        method = _method(spec, method, cli)
    adversary = spec.options.adversary
    if plants is not None and adversary is not None:
        low = max(adversary.starts, adversary.pool + 1)
        if plants < low:
            raise ConfigError(
                _name("plants", cli),
                f"value {plants} is out of range; allowed: integer >= {low} ([tune] "
                f"adversary: starts = {adversary.starts} <= plants, pool = {adversary.pool} "
                "< plants)",
            )
    return RunFlags(steps, plants, baselines, method)


def _method(spec: TuneSpec, method, cli: bool) -> Method:
    """``method`` checked as ``[tune] method`` is, against the spec's other options."""
    allowed = [m.value for m in Method]
    if method not in allowed:
        raise ConfigError(
            _name("method", cli),
            f"value {shown(method)} is not allowed; allowed: {', '.join(allowed)}",
        )
    o = spec.options
    if method != Method.GRADIENT and (o.adversary is not None or o.backtrack):
        raise ConfigError(
            _name("method", cli),
            f"value {shown(method)} is not combined with the spec's "
            f"{'adversary' if o.adversary is not None else 'backtrack = true'}; allowed: "
            "gradient",
        )
    return Method(method)


def apply_flags(spec: TuneSpec, flags: RunFlags) -> TuneSpec:
    """The spec the run tunes: ``steps`` and ``plants`` in place of the spec's."""
    if flags.steps is not None:
        spec = dataclasses.replace(
            spec, options=dataclasses.replace(spec.options, steps=flags.steps)
        )
    if flags.method is not None:
        spec = dataclasses.replace(
            spec, options=dataclasses.replace(spec.options, method=flags.method)
        )
    if flags.plants is not None:
        spec = dataclasses.replace(
            spec, sweep=dataclasses.replace(spec.sweep, samples=flags.plants)
        )
    return spec
