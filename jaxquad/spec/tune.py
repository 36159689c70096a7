"""Tuning specs: the ``[tune]`` options, the ``[objective]`` weights, ``[heldout]``.

A tuning spec is a sweep spec (law, reference, T, dt, seed, ``[fixed]``, ``[montecarlo]`` for
the training plants) plus::

    [tune]
    channels = ["z", "phi", "theta", "psi"]     # which channels' gains move (position
                                                #   references: "x", "y" too, the outer loop's)
    gains = ["lambda", "alpha"]                 # which gains ("c" too, if wanted)
    outer_gains = ["kp", "kd", "ki"]            # with x or y: the outer loop's gains that
                                                #   move (outer.<name>_xy; default the loop's
                                                #   own: pd kp, kd; pid kp, kd, ki; st lambda,
                                                #   alpha)
    steps = 60                                  # optimiser iterations (early stop on plateau)
    optimizer = "adam"                          # any optax optimiser by name: adam, sgd, adamw, ...
    learning_rate = 0.1                         # in box units: ln(random_search_box) per
                                                #   unit of log-gain (0.34 at the default box;
                                                #   0.03 where many gains move at once)
    clip = 1.0                                  # global-norm gradient clipping (box units)
    # or any optax chain, which then replaces clip + optimizer (learning rates inside, in
    # box units too):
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
                                                #   jaxquad.tuning.objective.stability_deficit)
                                                #   to J; runs then carry the a-posteriori bounds
                                                #   (Settings.stability)
    # min-max tuning (jaxquad.tuning.adversary): every `every` iterations, projected gradient
    # ascent of the per-plant objective under the current gains, from the `starts` worst
    # training plants, `steps` steps of Adam at `learning_rate` (box units: [0, 1] per
    # Monte Carlo field, the box being the fields' supports); the `keep` worst plants found
    # join a pool of at most `pool` adversarial plants that replace as many training plants
    adversary = { every = 5, starts = 4, steps = 3, learning_rate = 0.1, keep = 2, pool = 4 }
    # how the gains are searched (jaxquad.tuning.methods): "sep-cmaes" (the default:
    # separable CMA-ES, a diagonal covariance, on the true law; benchmarks/README.md, note
    # 36), "cmaes" (CMA-ES, full covariance), "tpe-cmaes" (TPE over the box for half
    # of `global_rollouts`, then CMA-ES from its best), "gradient" (one start, the loop above),
    # "multistart" (`starts` gradient starts at once from a quasi-random screen of
    # `init_candidates` gain sets, default 8 per start) or "cmaes-gradient" (CMA-ES, then
    # its `starts` best candidates polished by the gradient); adversary and backtrack need
    # "gradient"
    method = "sep-cmaes"
    starts = 8
    global_rollouts = 12800                     # at most; the global search stops earlier
    global_patience = 30                        #   after this many generations without a
                                                #   relative improvement of min_improvement
    sensitivities = "reverse"                   # or "forward" (one tangent per tuned gain)
    validation_plants = 32                      # the fixed batch every method chooses its
    validation_seed = 14                        #   result and stops early on (default seed:
                                                #   the spec's seed + 2)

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
import math
import os
from dataclasses import dataclass

from jaxquad.control.registry import check_gain_keys, tuned_gain_names
from jaxquad.errors import ConfigError
from jaxquad.physics.state import CHANNELS
from jaxquad.sim.batch import check_seed
from jaxquad.sim.settings import POSITION_REFERENCES, Settings
from jaxquad.spec.sections import MAX_SAMPLES
from jaxquad.spec.sweep import SweepSpec, parse_spec
from jaxquad.spec.tune_options import (
    DEFAULT_OUTER_GAINS,
    GAIN_NAMES,
    OUTER_GAIN_NAMES,
    TuneOptions,
    tune_error,
)
from jaxquad.spec.values import integer, non_negative, public_key, read_toml, section, spec_error

#: The indices an objective may weight (SPEC 9), per channel.
TERMS = ("ISE", "IAE", "ITSE", "ITAE", "MSE", "effort", "peak_u", "chattering")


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
    def validation_seed(self) -> int:
        """The validation plants' seed (:func:`validation_seed`)."""
        return validation_seed(self.options, self.sweep.seed)

    @property
    def inner_channels(self) -> tuple[str, ...]:
        """The tuned channels of the inner loops (z, phi, theta, psi; not x, y)."""
        return tuple(ch for ch in self.options.channels if ch in CHANNELS)

    @property
    def keys(self) -> list[str]:
        """Canonical dotted keys of the tuned gains, e.g. ``gains.z.lam``: channel major,
        then, with x or y tuned, the outer loop's (``outer.kp_xy``, ...)."""
        inner = [
            f"gains.{ch}.{GAIN_NAMES[g]}" for ch in self.inner_channels for g in self.options.gains
        ]
        if not {"x", "y"} & set(self.options.channels):
            return inner
        return inner + [f"outer.{OUTER_GAIN_NAMES[g]}" for g in self.options.outer_gains]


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
    options = _outer_gains(options, sweep, name)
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
    _check_validation_seed(options, sweep, heldout_seed, name)
    return TuneSpec(
        sweep=sweep,
        options=options,
        weights=weights,
        heldout_samples=heldout_samples,
        heldout_seed=heldout_seed,
    )


def validation_seed(options: TuneOptions, training_seed: int) -> int:
    """The seed of the validation plants: ``[tune] validation_seed``, or the training seed
    + 2 (the held-out plants' default is + 1, resampled training plants' + 1000 + k)."""
    if options.validation_seed is not None:
        return options.validation_seed
    return (training_seed + 2) % 2**32


def _check_validation_seed(options: TuneOptions, sweep: SweepSpec, heldout: int, name: str):
    """The validation plants must be other plants than every training batch and the
    held-out one: their seed differs from the training seed, the held-out seed and (with
    ``resample``) every step's seed + 1000 + k."""
    seed = validation_seed(options, sweep.seed)
    taken = {sweep.seed: "the training plants' seed", heldout: "the [heldout] seed"}
    if options.resample:
        first = sweep.seed + 1000
        if first <= seed < first + options.steps:
            taken[seed] = f"the seed of step {seed - first}'s resampled training plants"
    if seed in taken:
        raise ConfigError(
            f"{name}: [tune] validation_seed",
            f"value {seed} is {taken[seed]}; the validation plants must be other plants: "
            "choose another seed",
        )
    try:
        check_seed(seed)
    except ConfigError as exc:
        raise ConfigError(f"{name}: [tune] validation_seed", str(exc).split(": ", 1)[1]) from None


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
        raise tune_error(
            name,
            "adversary",
            "not with measurement noise (the worst case would be a property of one noise draw)",
        )
    named = list(sweep.fixed) + [d.key for d in sweep.mc]
    if any(k.startswith("wind.turbulence.") for k in named):
        raise tune_error(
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
        raise tune_error(name, "gains", str(exc).split(": ", 1)[1]) from None
    return options


def _outer_gains(options: TuneOptions, sweep: SweepSpec, name: str) -> TuneOptions:
    """x, y in ``[tune] channels`` only for a position reference and one outer loop; the
    outer gains tuned (``outer_gains``, default the loop's own) each read by that loop."""
    from jaxquad.references.outer_loop import OUTER_LOOPS

    xy = {"x", "y"} & set(options.channels)
    if not xy:
        if options.outer_gains is not None:
            raise tune_error(name, "outer_gains", "needs x or y in [tune] channels")
        return options
    if not sweep.settings.position:
        raise tune_error(
            name,
            "channels",
            f"{', '.join(sorted(xy))}: the outer loop's channels exist only for position "
            f"references, not {sweep.settings.reference!r}",
        )
    if "settings.outer" in sweep.grid:
        raise ConfigError(
            f"{name}: [grid] settings.outer",
            "a tuning spec tunes one outer loop; give it as outer = NAME",
        )
    loop = sweep.settings.outer
    chosen = options.outer_gains or DEFAULT_OUTER_GAINS[loop]
    for g in chosen:
        if OUTER_GAIN_NAMES[g] not in OUTER_LOOPS[loop]:
            reads = [k for k, leaf in OUTER_GAIN_NAMES.items() if leaf in OUTER_LOOPS[loop]]
            raise tune_error(
                name,
                "outer_gains",
                f"{g}: not read by the outer loop {loop!r}; allowed: {', '.join(reads)}",
            )
    return dataclasses.replace(options, outer_gains=tuple(chosen))


def parse_weights(objective: dict, reference, name: str) -> dict[str, dict[str, float]]:
    """``[objective.<ch>]`` tables as ``{ch: {term: float weight}}``; x and y are allowed
    channels for position references, the step-response indices (``overshoot``,
    ``rise_time``, ``settling_time``) terms for step references, and ``[objective.pos]``
    with the gust-rejection terms (``peak_deviation``, ``recovery_time``) for ``hold``."""
    from jaxquad.references import gust_rejection as gust
    from jaxquad.references.angles import STEP_REFERENCES
    from jaxquad.references.step_response import STEP_INDICES

    weights = {}
    allowed = list(CHANNELS) + (["x", "y"] if reference in POSITION_REFERENCES else [])
    allowed += [gust.CHANNEL] if reference in gust.GUST_REFERENCES else []
    # the step-response indices exist for the channels of a step reference
    terms_allowed = TERMS + (STEP_INDICES if reference in STEP_REFERENCES else ())
    if not isinstance(objective, dict):
        raise spec_error(name, "[objective]", "must be a table of [objective.<channel>] tables")
    for ch, terms in objective.items():
        if ch not in allowed or not isinstance(terms, dict):
            raise ConfigError(
                f"{name}: [objective.{ch}]", f"unknown channel; allowed: {', '.join(allowed)}"
            )
        here = gust.GUST_INDICES if ch == gust.CHANNEL else terms_allowed
        for term, w in terms.items():
            if term not in here or (ch in ("x", "y") and term not in TERMS):
                raise ConfigError(
                    f"{name}: [objective.{ch}] {term}",
                    f"unknown index; allowed: {', '.join(here)}",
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
