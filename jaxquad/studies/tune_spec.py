"""Tuning specs: the ``[tune]`` options, the ``[objective]`` weights, ``[heldout]``.

A tuning spec is a sweep spec (law, reference, T, dt, seed, ``[fixed]``, ``[montecarlo]`` for
the training plants) plus::

    [tune]
    channels = ["z", "phi", "theta", "psi"]     # which channels' gains move
    gains = ["lambda", "alpha"]                 # which gains ("c" too, if wanted)
    steps = 60                                  # optimiser iterations (early stop on plateau)
    optimizer = "adam"                          # any optax optimiser by name: adam, sgd, adamw, ...
    learning_rate = 0.1                         # in log-gain units
    clip = 1.0                                  # global-norm gradient clipping
    # or any optax chain, which then replaces clip + optimizer (learning rates inside):
    # chain = [{ transform = "clip_by_global_norm", max_norm = 1.0 },
    #          { transform = "add_decayed_weights", weight_decay = 1e-4 },
    #          { transform = "adam", learning_rate = 0.05, b1 = 0.8 }]
    resample = true                             # new training plants every step (else fixed)
    statistic = "cvar"                          # or "mean"
    cvar_level = 0.8
    eps_start = 0.5                             # smooth-law width, annealed to eps_end
    eps_end = 0.01
    patience = 15                               # early stop after this many steps without
    min_improvement = 1e-3                      #   a relative improvement of this much
    diverged_penalty = 100.0
    random_search_box = 30.0                    # candidates log-uniform in [g/box, g*box]
                                                #   (CMA-ES and TPE baselines: same box)
    gradient = "smooth"                         # or "straight-through": the true law forward,
                                                #   the surrogate's derivatives backward
    init_candidates = 0                         # multi-start: begin from the best of this many
                                                #   random candidates (true law; counted in rollouts)
    backtrack = false                           # true-law acceptance: a step whose true
    backtrack_factor = 0.5                      #   objective is worse than the best so far is
                                                #   undone and the step length shrinks by this
                                                #   factor (grows back by 1/sqrt(factor) on success)
    stability_weight = 0.0                      # > 0: add this weight times the (3.4)
                                                #   deficit of every tuned channel (see
                                                #   jaxquad.studies.tune_objective.stability_deficit)
                                                #   to J; runs then carry the a-posteriori bounds
                                                #   (Settings.stability)
    # min-max tuning (jaxquad.studies.minmax): every `every` iterations, projected gradient
    # ascent of the per-plant objective under the current gains, from the `starts` worst
    # training plants, `steps` steps of Adam at `learning_rate` (box units: [0, 1] per
    # Monte Carlo field, the box being the fields' supports); the `keep` worst plants found
    # join a pool of at most `pool` adversarial plants that replace as many training plants
    adversary = { every = 5, starts = 4, steps = 3, learning_rate = 0.1, keep = 2, pool = 4 }

    [objective.z]                               # weights per channel and index
    ITAE = 1.0
    chattering = 1e-4

    [heldout]                                   # plants nobody tunes on
    samples = 256
    seed = 99

Everything is validated here, once, before anything runs: :class:`TuneOptions` holds the
``[tune]`` table as typed fields, and the tuner reads only those.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import os
from dataclasses import dataclass
from typing import Any

import numpy as np
import optax

from jaxquad.control.registry import check_gain_keys, tuned_gain_names
from jaxquad.errors import ConfigError
from jaxquad.physics.params import ChannelGains
from jaxquad.physics.state import CHANNELS
from jaxquad.sim.batch import check_seed
from jaxquad.sim.settings import POSITION_REFERENCES, Settings
from jaxquad.studies.spec import MAX_SAMPLES, SweepSpec, parse_spec, public_key, read_toml
from jaxquad.studies.spec_values import (
    boolean,
    choice,
    integer,
    is_number,
    names,
    non_negative,
    positive,
    real,
    section,
    shown,
    spec_error,
)

#: Most optimiser iterations (a typo beyond this, not a tuning budget).
MAX_STEPS = 100_000
#: Most multi-start candidates: they are rolled out on the training plants in one batch.
MAX_INIT_CANDIDATES = 100_000
#: The indices an objective may weight (SPEC 9), per channel.
TERMS = ("ISE", "IAE", "ITSE", "ITAE", "MSE", "effort", "peak_u", "chattering")
#: Public gain names of ``[tune] gains`` -> leaf names of ChannelGains: every gain but the
#: output limit u_max (tuned in log space, so it must be finite and positive; it is a design
#: limit, not a tuning knob). Which of them the chosen controller reads is checked with the
#: sweep's settings (:func:`parse_tune_spec`).
GAIN_NAMES = {
    ("lambda" if f.name == "lam" else f.name): f.name
    for f in dataclasses.fields(ChannelGains)
    if f.name != "u_max"
}


class Gradient(enum.StrEnum):
    """Where the tuner's gradient comes from (``[tune] gradient``)."""

    #: the smooth surrogate law of SPEC 6, forward and backward
    SMOOTH = "smooth"
    #: the true law forward, the surrogate's derivatives backward
    STRAIGHT_THROUGH = "straight-through"

    @property
    def settings_smooth(self) -> bool | str:
        """The value of :attr:`Settings.smooth` for the gradient rollouts."""
        return True if self is Gradient.SMOOTH else "straight-through"


class Statistic(enum.StrEnum):
    """How the per-plant objectives are combined (``[tune] statistic``)."""

    MEAN = "mean"  #: the mean over the plants
    CVAR = "cvar"  #: the mean of the worst (1 - cvar_level) share of the plants


@dataclass(frozen=True)
class Adversary:
    """``[tune] adversary``, validated (:meth:`from_table`): the falsification steps of
    min-max tuning (:mod:`jaxquad.studies.minmax`). Names follow ``[falsify]``'s.

    Attributes:
        every: a falsification round after every this many tuning iterations, integer >= 1.
        starts: the ascent starts from this many of the worst current training plants
            (under the current gains, true law), integer >= 1 (<= the training plants).
        steps: ascent steps per round, integer >= 1; each costs 2 ``starts`` rollouts (the
            surrogate's gradient and the true law's score).
        learning_rate: Adam's step in box units (each Monte Carlo field's support mapped to
            [0, 1]), > 0.
        keep: the worst this many plants found in a round join the pool, integer >= 1
            (<= ``starts``).
        pool: at most this many adversarial plants in the training batch, integer >=
            ``keep`` (< the training plants); they replace as many drawn plants.
    """

    every: int = 5
    starts: int = 4
    steps: int = 3
    learning_rate: float = 0.1
    keep: int = 2
    pool: int = 4

    @classmethod
    def from_table(cls, table, name: str = "tune.toml") -> Adversary | None:
        """Validate an ``adversary = { ... }`` table (missing keys take the defaults; None:
        no adversary); errors name ``[tune] adversary.<key>`` and the allowed range."""
        if table is None:
            return None
        if not isinstance(table, dict):
            raise _fail(
                name,
                "adversary",
                f"must be a table {{ {', '.join(ADVERSARY_DEFAULTS)} }}, got {table!r}",
            )
        unknown = set(table) - set(ADVERSARY_DEFAULTS)
        if unknown:
            raise _fail(
                name,
                f"adversary.{sorted(unknown)[0]}",
                f"unknown key; allowed: {', '.join(ADVERSARY_DEFAULTS)}",
            )
        raw = {**ADVERSARY_DEFAULTS, **table}
        for k in ("every", "starts", "steps", "keep", "pool"):
            v = raw[k]
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise _fail(
                    name, f"adversary.{k}", f"value {v!r} out of range; allowed: integer >= 1"
                )
        v = raw["learning_rate"]
        if not (is_number(v) and math.isfinite(v) and v > 0):
            raise _fail(
                name, "adversary.learning_rate", f"value {v!r} out of range; allowed: finite, > 0"
            )
        if raw["keep"] > raw["starts"]:
            raise _fail(
                name,
                "adversary.keep",
                f"value {raw['keep']} out of range; allowed: integer in [1, starts = "
                f"{raw['starts']}]",
            )
        if raw["pool"] < raw["keep"]:
            raise _fail(
                name,
                "adversary.pool",
                f"value {raw['pool']} out of range; allowed: integer >= keep = {raw['keep']}",
            )
        return cls(**raw)

    def check_plants(self, samples: int, name: str) -> None:
        """``starts`` and ``pool`` against the ``samples`` training plants of a step."""
        if self.starts > samples:
            raise _fail(
                name,
                "adversary.starts",
                f"value {self.starts} out of range; allowed: integer in [1, samples = {samples}]",
            )
        if self.pool >= samples:
            raise _fail(
                name,
                "adversary.pool",
                f"value {self.pool} out of range; allowed: integer in [keep = {self.keep}, "
                f"samples - 1 = {samples - 1}] (some drawn plants must stay)",
            )

    def rollouts(self) -> int:
        """Rollouts of one round: each ascent step's gradient and true score, every start."""
        return 2 * self.starts * self.steps


#: The ``adversary`` keys and their defaults, in the order the error messages list them.
ADVERSARY_DEFAULTS = {f.name: f.default for f in dataclasses.fields(Adversary)}


@dataclass(frozen=True)
class TuneOptions:
    """The ``[tune]`` table, validated (:meth:`from_table`). Field order is the key order of
    the error messages; numbers keep the type the TOML gave them (int or float).

    Attributes:
        channels: channels whose gains move, a subset of z, phi, theta, psi.
        gains: public names of the gains that move in every tuned channel: lambda, alpha, c.
        steps: optimiser iterations, integer >= 1 (fewer after an early stop).
        optimizer: name of an optax optimiser (``optax.<name>(learning_rate)``); unused when
            ``chain`` is given.
        learning_rate: step size of ``optimizer`` in log-gain units, > 0.
        clip: global-norm clipping of the gradient in log-gain units, > 0.
        resample: draw new training plants at every step (else the spec's plants throughout).
        statistic: mean, or CVaR at ``cvar_level``, of the per-plant objectives.
        cvar_level: CVaR level a in [0, 1): the mean of the worst ceil((1 - a) B) plants.
        eps_start, eps_end: width of the smooth law's boundary layer (in units of the sliding
            variable), > 0, annealed geometrically from the first to the last iteration.
        patience: early stop after this many iterations without an improvement of the true
            objective by ``min_improvement`` (relative), integer >= 1.
        min_improvement: relative improvement that resets ``patience`` (a fraction, >= 0).
        diverged_penalty: added to a plant's J when it diverged (objective units, >= 0).
        random_search_box: random candidates are log-uniform in [g/box, g*box] around the
            initial gains g, > 0 (the box is a factor, not a log).
        init_candidates: multi-start: begin from the best of this many random candidates on
            the training plants (true law), integer >= 0; 0: start from the initial gains.
        stability_weight: weight of the (3.4) deficit (log units) of every tuned channel in
            J, >= 0; 0: no penalty (and no a-posteriori bounds in the runs).
        gradient: :class:`Gradient`, the rollouts the gradient is taken through.
        backtrack: true-law acceptance: a step that does not improve the best true objective
            (on the fixed training plants) is undone and retried shorter.
        backtrack_factor: the step-length factor of a retry, in (0, 1); an accepted step
            grows it back by 1/sqrt(factor), up to 1.
        chain: optax transforms ``({"transform": name, <arguments>}, ...)`` that replace
            ``clip`` + ``optimizer``, or None.
        adversary: :class:`Adversary`, the min-max tuning's falsification steps, or None
            (plain robust tuning).
    """

    channels: tuple[str, ...] = tuple(CHANNELS)
    gains: tuple[str, ...] = ("lambda", "alpha")
    steps: int = 60
    optimizer: str = "adam"
    learning_rate: float = 0.1
    clip: float = 1.0
    resample: bool = True
    statistic: Statistic = Statistic.CVAR
    cvar_level: float = 0.8
    eps_start: float = 0.5
    eps_end: float = 0.01
    patience: int = 15
    min_improvement: float = 1e-3
    diverged_penalty: float = 100.0
    random_search_box: float = 30.0
    init_candidates: int = 0
    stability_weight: float = 0.0
    gradient: Gradient = Gradient.SMOOTH
    backtrack: bool = False
    backtrack_factor: float = 0.5
    chain: tuple[dict[str, Any], ...] | None = None
    adversary: Adversary | None = None

    @classmethod
    def from_table(cls, table: dict, name: str = "tune.toml") -> TuneOptions:
        """Validate a ``[tune]`` table (missing keys take the defaults); errors name the key,
        prefixed with ``name`` (the spec file's base name)."""
        if not isinstance(table, dict):
            raise spec_error(name, "[tune]", "must be a table")
        unknown = set(table) - set(TUNE_DEFAULTS)
        if unknown:
            raise ConfigError(
                f"{name}: [tune] {sorted(unknown)[0]}",
                f"unknown key; allowed: {', '.join(TUNE_DEFAULTS)}",
            )
        raw = {**TUNE_DEFAULTS, **table}
        for key, check in _CHECKS.items():  # in the key order of TUNE_DEFAULTS
            check(raw[key], name, f"[tune] {key}")
        if raw["chain"] is not None:
            _optax_chain(raw["chain"], name)  # errors name the transform and its arguments
        _check_optimizer(raw, name)
        if raw["backtrack"] and raw["adversary"] is not None:
            raise _fail(
                name,
                "adversary",
                "not combined with backtrack = true (backtracking judges every iterate on "
                "fixed plants; the adversary changes them)",
            )
        chain = raw["chain"]
        return cls(
            **{
                **raw,
                "channels": tuple(raw["channels"]),
                "gains": tuple(raw["gains"]),
                "statistic": Statistic(raw["statistic"]),
                "gradient": Gradient(raw["gradient"]),
                "chain": None if chain is None else tuple(dict(c) for c in chain),
                "adversary": Adversary.from_table(raw["adversary"], name),
            }
        )

    @property
    def cvar(self) -> bool:
        """Whether the statistic is CVaR (else the mean)."""
        return self.statistic is Statistic.CVAR


#: The ``[tune]`` keys and their defaults, in the order the error messages list them.
TUNE_DEFAULTS = {f.name: f.default for f in dataclasses.fields(TuneOptions)}


def _fail(name: str, key: str, message: str) -> ConfigError:
    return ConfigError(f"{name}: [tune] {key}", message)


def _checks() -> dict:
    """The check of every ``[tune]`` key but ``chain`` and ``adversary`` (each validated by
    its own parser): ``check(value, file name, where)`` raises naming the key and the range."""
    gradients = [g.value for g in Gradient]
    statistics = [st.value for st in Statistic]
    return {
        "channels": lambda v, n, w: names(v, CHANNELS, n, w, "channel"),
        "gains": lambda v, n, w: names(v, GAIN_NAMES, n, w, "gain"),
        "steps": lambda v, n, w: integer(v, n, w, 1, MAX_STEPS),
        "optimizer": lambda v, n, w: None,  # built with the learning rate: _check_optimizer
        "learning_rate": positive,
        "clip": positive,
        "resample": boolean,
        "statistic": lambda v, n, w: choice(v, statistics, n, w),
        "cvar_level": lambda v, n, w: real(v, n, w, 0, 1, open_high=True),
        "eps_start": positive,
        "eps_end": positive,
        "patience": lambda v, n, w: integer(v, n, w, 1),
        "min_improvement": non_negative,
        "diverged_penalty": non_negative,
        "random_search_box": positive,
        "init_candidates": lambda v, n, w: integer(v, n, w, 0, MAX_INIT_CANDIDATES),
        "stability_weight": non_negative,
        "gradient": lambda v, n, w: choice(v, gradients, n, w),
        "backtrack": boolean,
        "backtrack_factor": lambda v, n, w: real(v, n, w, 0, 1, open_low=True, open_high=True),
    }


_CHECKS = _checks()


def _check_optimizer(raw: dict, name: str) -> None:
    """``optimizer`` names an optax optimiser: a public optax function that, given the
    learning rate, makes a gradient transformation that initialises (``"__name__"``,
    ``"chain"`` or ``"tree_utils"`` are refused here, not at the first step)."""
    opt = raw["optimizer"]
    tx = None
    if isinstance(opt, str) and opt.isidentifier() and not opt.startswith("_"):
        fn = getattr(optax, opt, None)
        try:
            tx = fn(raw["learning_rate"])
            tx.init({"gains": np.zeros(1)})
        except Exception:  # any failure of a name that is not an optimiser means the same
            tx = None
    if not isinstance(tx, optax.GradientTransformation):
        raise spec_error(
            name,
            "[tune] optimizer",
            f"unknown optax optimiser {shown(opt)}; allowed: the name of an optax optimiser "
            "taking a learning rate (adam, adamw, sgd, rmsprop, lion, ...)",
        )


def build_optimiser(options: TuneOptions) -> optax.GradientTransformation:
    """``[tune] chain`` as an optax chain, or clip_by_global_norm(clip) + optimizer(lr)."""
    if options.chain is None:
        return optax.chain(
            optax.clip_by_global_norm(options.clip),
            getattr(optax, options.optimizer)(options.learning_rate),
        )
    return _optax_chain(options.chain)


def _optax_chain(chain, name: str = "tune.toml") -> optax.GradientTransformation:
    """The optax chain of a ``[tune] chain`` list; errors name the item and its arguments."""
    if not isinstance(chain, (list, tuple)) or not chain:
        raise _fail(
            name,
            "chain",
            'must be a non-empty list of tables { transform = "<optax name>", <arguments> }',
        )
    parts = []
    for i, item in enumerate(chain):
        where = f"{name}: [tune] chain[{i}]"
        if not isinstance(item, dict) or "transform" not in item:
            raise ConfigError(where, 'needs transform = "<optax name>" (e.g. "adam")')
        kwargs = {k: v for k, v in item.items() if k != "transform"}
        fn = getattr(optax, str(item["transform"]), None)
        if not callable(fn):
            raise ConfigError(
                f"{where} transform", f"unknown optax transform {item['transform']!r}"
            )
        try:
            parts.append(fn(**kwargs))
        except (TypeError, ValueError) as exc:
            raise ConfigError(
                f"{where} {item['transform']}", f"bad arguments {kwargs}: {exc}"
            ) from None
    return optax.chain(*parts)


# ----------------------------------------------------------------------------- the spec
@dataclass(frozen=True)
class TuneSpec:
    """A parsed tuning spec: the training-plant sweep, the tuner's options, the weights.

    Attributes:
        sweep: the sweep spec of the training plants (settings, base parameters, Monte Carlo
            fields; ``sweep.samples`` plants per step, ``sweep.seed`` their seed).
        options: the validated ``[tune]`` table.
        weights: ``{channel: {index name: weight}}`` of the per-plant objective (x, y too
            for position references); weights >= 0.
        heldout_samples, heldout_seed: size and seed of the held-out plants.
    """

    sweep: SweepSpec
    options: TuneOptions
    weights: dict  # channel -> {term: weight}
    heldout_samples: int
    heldout_seed: int

    @property
    def settings(self) -> Settings:
        """The runs' settings: the sweep's, with the (3.4) bounds on when they are penalised."""
        st = self.sweep.settings
        if self.options.stability_weight > 0 and not st.stability:
            st = dataclasses.replace(st, stability=True)
        return st

    @property
    def keys(self) -> list[str]:
        """Canonical dotted keys of the tuned gains, e.g. ``gains.z.lam``: channel major."""
        return [
            f"gains.{ch}.{GAIN_NAMES[g]}"
            for ch in self.options.channels
            for g in self.options.gains
        ]


def load_tune_spec(path: str) -> TuneSpec:
    """Read and validate a tuning spec; errors name the offending key."""
    return parse_tune_spec(read_toml(path), path)


def parse_tune_spec(raw: dict, path: str = "tune.toml") -> TuneSpec:
    """Validate a tuning spec given as a mapping (the parsed TOML); ``path`` names it in
    errors. The ``[tune]`` table is checked first, then ``[objective]``, ``[heldout]``'s keys,
    the sweep part, and the held-out seed."""
    raw = dict(raw)
    name = os.path.basename(path)
    tune = dict(section(raw, "tune", name))
    objective = section(raw, "objective", name)
    heldout = section(raw, "heldout", name)
    for key in ("tune", "objective", "heldout"):
        raw.pop(key, None)
    options = TuneOptions.from_table(tune, name)
    weights = parse_weights(objective, raw.get("reference"), name)
    for k in sorted(set(heldout) - {"samples", "seed"}):
        raise ConfigError(f"{name}: [heldout] {k}", "unknown key; allowed: samples, seed")
    heldout_samples = integer(
        heldout.get("samples", 256), name, "[heldout] samples", 1, MAX_SAMPLES
    )
    sweep = parse_spec(raw, path)
    if "settings.controller" in sweep.grid:
        raise ConfigError(
            f"{name}: [grid] settings.controller",
            "a tuning spec tunes one controller; give it as controller = NAME",
        )
    options = _gains_for_controller(options, "gains" in tune, sweep.settings.controller, name)
    if not sweep.mc:
        raise ConfigError(
            f"{name}: [montecarlo]", "a tuning spec needs training plants ([montecarlo.fields])"
        )
    if options.adversary is not None:
        options.adversary.check_plants(sweep.samples, name)
        _check_box(sweep, name)
    heldout_seed = heldout.get("seed", (sweep.seed + 1) % 2**32)
    try:
        check_seed(heldout_seed)
    except ConfigError as exc:
        raise ConfigError(f"{name}: [heldout] seed", str(exc).split(": ", 1)[1]) from None
    return TuneSpec(
        sweep=sweep,
        options=options,
        weights=weights,
        heldout_samples=heldout_samples,
        heldout_seed=heldout_seed,
    )


def _check_box(sweep: SweepSpec, name: str) -> None:
    """The adversary searches the Monte Carlo fields' supports: each must be bounded; no
    measurement noise or turbulence (the worst case would be a property of one random draw,
    as ``jaxquad falsify`` refuses them)."""
    for d in sweep.mc:
        lo, hi = d.support()
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise ConfigError(
                f"{name}: [montecarlo.fields] {public_key(d.key)}",
                f"{d.dist} is unbounded; [tune] adversary searches the fields' supports: use "
                "uniform or truncnormal",
            )
    if sweep.settings.noise:
        raise _fail(
            name,
            "adversary",
            "not with measurement noise (the worst case would be a property of one noise draw)",
        )
    named = list(sweep.fixed) + [d.key for d in sweep.mc]
    if any(k.startswith("wind.turbulence.") for k in named):
        raise _fail(
            name,
            "adversary",
            "not with turbulence (the worst case would be a property of one random draw); "
            "allowed: the mean wind and gusts (wind.mean.*, wind.gust.*)",
        )


def _gains_for_controller(
    options: TuneOptions, given: bool, controller: str, name: str
) -> TuneOptions:
    """The tuned gains checked against what ``controller`` reads; when ``[tune] gains`` is
    not given, the controller's gains except c and u_max (lambda, alpha for super-twisting)."""
    if not given:
        return dataclasses.replace(options, gains=tuned_gain_names(controller))
    try:
        check_gain_keys([f"gains.z.{g}" for g in options.gains], controller)
    except ConfigError as exc:
        raise _fail(name, "gains", str(exc).split(": ", 1)[1]) from None
    return options


def parse_weights(objective: dict, reference, name: str) -> dict[str, dict[str, float]]:
    """``[objective.<ch>]`` tables as ``{ch: {term: float weight}}``; x and y are allowed
    channels for position references, the step-response indices (``overshoot``,
    ``rise_time``, ``settling_time``) terms for step references."""
    from jaxquad.references.angles import STEP_REFERENCES
    from jaxquad.references.step_response import STEP_INDICES

    weights = {}
    allowed = list(CHANNELS) + (["x", "y"] if reference in POSITION_REFERENCES else [])
    # the step-response indices exist for the channels of a step reference
    terms_allowed = TERMS + (STEP_INDICES if reference in STEP_REFERENCES else ())
    if not isinstance(objective, dict):
        raise spec_error(name, "[objective]", "must be a table of [objective.<channel>] tables")
    for ch, terms in objective.items():
        if ch not in allowed or not isinstance(terms, dict):
            raise ConfigError(
                f"{name}: [objective.{ch}]", f"unknown channel; allowed: {', '.join(allowed)}"
            )
        for term, w in terms.items():
            if term not in terms_allowed or (ch in ("x", "y") and term not in TERMS):
                raise ConfigError(
                    f"{name}: [objective.{ch}] {term}",
                    f"unknown index; allowed: {', '.join(terms_allowed)}",
                )
            # a nan or inf weight makes every J nan or inf: no ranking, no verdict
            non_negative(w, name, f"[objective.{ch}] {term}")
        weights[ch] = {t: float(w) for t, w in terms.items()}
    if not any(w > 0 for terms in weights.values() for w in terms.values()):
        raise ConfigError(
            f"{name}: [objective]",
            "empty or all zero: give at least one weight > 0, e.g. [objective.z] ITAE = 1",
        )
    return weights
