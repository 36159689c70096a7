"""The ``[tune]`` table as typed, frozen options: :class:`TuneOptions` (with the min-max
tuning's :class:`Adversary`, the :class:`Gradient` source and the :class:`Statistic`), every
key checked here once (:meth:`TuneOptions.from_table`); the tuner reads only these fields.
The layout of the table is :mod:`jaxquad.spec.tune`'s docstring."""

from __future__ import annotations

import dataclasses
import enum
import math
from dataclasses import dataclass
from typing import Any

from jaxquad.errors import ConfigError
from jaxquad.physics.state import CHANNELS
from jaxquad.spec.optimiser import check_optimizer, optax_chain
from jaxquad.spec.tune_names import (  # noqa: F401 (re-exported: the names [tune] reads)
    DEFAULT_OUTER_GAINS,
    GAIN_NAMES,
    OUTER_GAIN_NAMES,
    TUNED_CHANNELS,
)
from jaxquad.spec.values import (
    boolean,
    choice,
    integer,
    is_number,
    names,
    non_negative,
    positive,
    real,
    spec_error,
)

#: Most optimiser iterations (a typo beyond this, not a tuning budget).
MAX_STEPS = 100_000


#: Most multi-start candidates: they are rolled out on the training plants in one batch.
MAX_INIT_CANDIDATES = 100_000


#: Most gradient starts at once (each costs a batch of the training plants per step).
MAX_STARTS = 1024
#: Most validation plants (rolled out with every candidate the selection judges).
MAX_VALIDATION_PLANTS = 100_000
#: Most rollouts of a global search (a typo beyond this, not a budget).
MAX_GLOBAL_ROLLOUTS = 100_000_000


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


class Method(enum.StrEnum):
    """How ``jaxquad tune`` searches the gains (``[tune] method``;
    :mod:`jaxquad.tuning.methods`)."""

    #: one gradient start (from the initial gains or the best random candidate), with
    #: backtracking, patience and min-max rounds as configured
    GRADIENT = "gradient"
    #: ``starts`` gradient starts at once: the initial gains and the best of a quasi-random
    #: screen of the box (``init_candidates`` candidates, default 8 per start)
    MULTISTART = "multistart"
    #: CMA-ES alone, ``global_rollouts`` rollouts (no gradient)
    CMAES = "cmaes"
    #: separable CMA-ES (diagonal covariance) alone, ``global_rollouts`` rollouts
    SEP_CMAES = "sep-cmaes"
    #: CMA-ES for ``global_rollouts``, then its ``starts`` best distinct candidates
    #: polished by the multi-start gradient
    CMAES_GRADIENT = "cmaes-gradient"
    #: TPE (optuna) for half of ``global_rollouts``, exploring the box, then CMA-ES from
    #: TPE's best candidate with a step of an eighth of the box for the other half
    TPE_CMAES = "tpe-cmaes"

    @property
    def gradient_steps(self) -> bool:
        """Whether the method takes gradient steps (else it is derivative-free only)."""
        return self in (Method.GRADIENT, Method.MULTISTART, Method.CMAES_GRADIENT)


class Statistic(enum.StrEnum):
    """How the per-plant objectives are combined (``[tune] statistic``)."""

    MEAN = "mean"  #: the mean over the plants
    CVAR = "cvar"  #: the mean of the worst (1 - cvar_level) share of the plants


@dataclass(frozen=True)
class Adversary:
    """``[tune] adversary``, validated (:meth:`from_table`): the falsification steps of
    min-max tuning (:mod:`jaxquad.tuning.adversary`). Names follow ``[falsify]``'s.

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
            raise tune_error(
                name,
                "adversary",
                f"must be a table {{ {', '.join(ADVERSARY_DEFAULTS)} }}, got {table!r}",
            )
        unknown = set(table) - set(ADVERSARY_DEFAULTS)
        if unknown:
            raise tune_error(
                name,
                f"adversary.{sorted(unknown)[0]}",
                f"unknown key; allowed: {', '.join(ADVERSARY_DEFAULTS)}",
            )
        raw = {**ADVERSARY_DEFAULTS, **table}
        for k in ("every", "starts", "steps", "keep", "pool"):
            v = raw[k]
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise tune_error(
                    name, f"adversary.{k}", f"value {v!r} out of range; allowed: integer >= 1"
                )
        v = raw["learning_rate"]
        if not (is_number(v) and math.isfinite(v) and v > 0):
            raise tune_error(
                name, "adversary.learning_rate", f"value {v!r} out of range; allowed: finite, > 0"
            )
        if raw["keep"] > raw["starts"]:
            raise tune_error(
                name,
                "adversary.keep",
                f"value {raw['keep']} out of range; allowed: integer in [1, starts = "
                f"{raw['starts']}]",
            )
        if raw["pool"] < raw["keep"]:
            raise tune_error(
                name,
                "adversary.pool",
                f"value {raw['pool']} out of range; allowed: integer >= keep = {raw['keep']}",
            )
        return cls(**raw)

    def check_plants(self, samples: int, name: str) -> None:
        """``starts`` and ``pool`` against the ``samples`` training plants of a step."""
        if self.starts > samples:
            raise tune_error(
                name,
                "adversary.starts",
                f"value {self.starts} out of range; allowed: integer in [1, samples = {samples}]",
            )
        if self.pool >= samples:
            raise tune_error(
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
        channels: channels whose gains move, a subset of z, phi, theta, psi and, for
            position references, x and y (either or both: the outer loop's horizontal gains,
            shared by the two axes, ``outer_gains``).
        outer_gains: with x or y in ``channels``: which outer-loop gains move (``kp``,
            ``kd``, ``ki``, ``lambda``, ``alpha``, ``c``: the keys ``outer.<name>_xy``), each
            read by the spec's outer loop; None: the loop's own (pd: kp, kd; pid: kp, kd,
            ki; st: lambda, alpha).
        gains: public names of the gains that move in every tuned channel: lambda, alpha, c.
        steps: optimiser iterations, integer >= 1 (fewer after an early stop).
        optimizer: name of an optax optimiser (``optax.<name>(learning_rate)``); unused when
            ``chain`` is given.
        learning_rate: step size of ``optimizer`` in box units (a log-gain divided by
            ``ln(random_search_box)``: :func:`jaxquad.spec.optimiser.in_box_units`), > 0.
        clip: global-norm clipping of the gradient in box units, > 0.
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
            ``clip`` + ``optimizer`` (acting in box units too), or None.
        adversary: :class:`Adversary`, the min-max tuning's falsification steps, or None
            (plain robust tuning).
        method: :class:`Method`, how the gains are searched (:mod:`jaxquad.tuning.methods`).
        starts: gradient starts tuned at once by ``multistart`` and ``cmaes-gradient``
            (one batch of starts x plants per step), integer >= 1.
        global_rollouts: the rollouts of the global search of ``sep-cmaes``, ``cmaes``,
            ``tpe-cmaes`` and ``cmaes-gradient`` (on the training plants, true law; the
            validation plants' scores of its new bests come on top and are counted in the
            run's rollouts), integer >= 1.
        global_patience: the global search stops after this many generations without an
            improvement of ``min_improvement`` (relative), integer >= 1.
        sensitivities: how the multi-start gradient is propagated: ``reverse`` (the
            checkpointed scan's adjoint) or ``forward`` (one tangent per tuned gain).
        validation_plants: plants of the fixed validation batch every method chooses its
            result and decides its early stop on (:mod:`jaxquad.tuning.validation`),
            integer >= 1.
        validation_seed: their seed, or None: the spec's seed + 2 (the held-out plants'
            default is seed + 1, resampled training plants' seed + 1000 + k); it must differ
            from every training and held-out seed (:func:`jaxquad.spec.tune.parse_tune_spec`).
    """

    channels: tuple[str, ...] = tuple(CHANNELS)
    gains: tuple[str, ...] = ("lambda", "alpha")
    outer_gains: tuple[str, ...] | None = None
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
    method: Method = Method.SEP_CMAES
    starts: int = 8
    global_rollouts: int = 12_800
    global_patience: int = 30
    sensitivities: str = "reverse"
    validation_plants: int = 32
    validation_seed: int | None = None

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
            optax_chain(raw["chain"], name)  # errors name the transform and its arguments
        check_optimizer(raw, name)
        if raw["method"] != Method.GRADIENT:
            _check_gradient_only(raw, "method" in table, name)
        if raw["backtrack"] and raw["adversary"] is not None:
            raise tune_error(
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
                "outer_gains": None if raw["outer_gains"] is None else tuple(raw["outer_gains"]),
                "statistic": Statistic(raw["statistic"]),
                "gradient": Gradient(raw["gradient"]),
                "chain": None if chain is None else tuple(dict(c) for c in chain),
                "adversary": Adversary.from_table(raw["adversary"], name),
                "method": Method(raw["method"]),
            }
        )

    @property
    def cvar(self) -> bool:
        """Whether the statistic is CVaR (else the mean)."""
        return self.statistic is Statistic.CVAR


#: The ``[tune]`` keys and their defaults, in the order the error messages list them.
TUNE_DEFAULTS = {f.name: f.default for f in dataclasses.fields(TuneOptions)}


def tune_error(name: str, key: str, message: str) -> ConfigError:
    return ConfigError(f"{name}: [tune] {key}", message)


def _check_gradient_only(raw: dict, method_given: bool, name: str) -> None:
    """Refuse ``adversary`` or ``backtrack = true`` with a method other than ``gradient``:
    only the single-start loop reads them, elsewhere they would change nothing."""
    for key, used in (("adversary", raw["adversary"] is not None), ("backtrack", raw["backtrack"])):
        if used:
            method = str(raw["method"]) + ("" if method_given else ", the default")
            raise tune_error(
                name,
                key,
                f'is read only by method = "gradient" (the single-start loop); the method '
                f'here is {method!r}: set method = "gradient" or remove {key}',
            )


def _checks() -> dict:
    """The check of every ``[tune]`` key but ``chain`` and ``adversary`` (each validated by
    its own parser): ``check(value, file name, where)`` raises naming the key and the range."""
    gradients = [g.value for g in Gradient]
    statistics = [st.value for st in Statistic]
    return {
        "channels": lambda v, n, w: names(v, TUNED_CHANNELS, n, w, "channel"),
        "gains": lambda v, n, w: names(v, GAIN_NAMES, n, w, "gain"),
        "outer_gains": lambda v, n, w: v is None or names(v, OUTER_GAIN_NAMES, n, w, "gain"),
        "steps": lambda v, n, w: integer(v, n, w, 1, MAX_STEPS),
        "optimizer": lambda v, n, w: None,  # built with the learning rate: check_optimizer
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
        "method": lambda v, n, w: choice(v, [m.value for m in Method], n, w),
        "starts": lambda v, n, w: integer(v, n, w, 1, MAX_STARTS),
        "global_rollouts": lambda v, n, w: integer(v, n, w, 1, MAX_GLOBAL_ROLLOUTS),
        "global_patience": lambda v, n, w: integer(v, n, w, 1),
        "sensitivities": lambda v, n, w: choice(v, ["reverse", "forward"], n, w),
        "validation_plants": lambda v, n, w: integer(v, n, w, 1, MAX_VALIDATION_PLANTS),
        "validation_seed": lambda v, n, w: None if v is None else integer(v, n, w, 0, 2**32 - 1),
    }


_CHECKS = _checks()
