"""The tuner's optax optimiser from the ``[tune]`` options: ``clip`` + ``optimizer`` by name,
or a ``[tune] chain`` of optax transforms; both checked when the spec is read."""

from __future__ import annotations

import numpy as np
import optax

from jaxquad.errors import ConfigError
from jaxquad.spec.values import shown, spec_error


def check_optimizer(raw: dict, name: str) -> None:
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


def build_optimiser(options) -> optax.GradientTransformation:
    """``[tune] chain`` as an optax chain, or clip_by_global_norm(clip) + optimizer(lr), of
    ``options`` (a :class:`~jaxquad.spec.tune_options.TuneOptions`), acting in units of the
    search box (:func:`in_box_units`, ``ln(random_search_box)``): a learning rate of 0.1
    is a tenth of the box's half-width whatever the box."""
    if options.chain is None:
        inner = optax.chain(
            optax.clip_by_global_norm(options.clip),
            getattr(optax, options.optimizer)(options.learning_rate),
        )
    else:
        inner = optax_chain(options.chain)
    return in_box_units(inner, float(np.log(options.random_search_box)))


def in_box_units(inner: optax.GradientTransformation, unit: float) -> optax.GradientTransformation:
    """``inner`` applied to the log-gains theta measured in ``unit`` (u = theta / unit):
    the gradient it sees is unit * dJ/dtheta, the parameters u, and its update du moves
    theta by unit * du. So a learning rate, a clipping norm or a weight decay means the
    same fraction of the box on every spec; with the default box (30, unit ln 30 = 3.40)
    Adam's first step moves each log-gain by 3.4 times its learning rate.

    Why: tuned gains lie up to ln(box) from the start, so a step sized in log-gain units
    would have to be re-chosen with every box to cross it in a few dozen iterations
    (benchmarks/README.md, note 41)."""

    def to_u(tree):
        return None if tree is None else optax.tree.scale(1.0 / unit, tree)

    def init(params):
        return inner.init(to_u(params))

    def update(grads, state, params=None):
        updates, state = inner.update(optax.tree.scale(unit, grads), state, to_u(params))
        return optax.tree.scale(unit, updates), state

    return optax.GradientTransformation(init, update)


def optax_chain(chain, name: str = "tune.toml") -> optax.GradientTransformation:
    """The optax chain of a ``[tune] chain`` list; errors name the item and its arguments."""
    if not isinstance(chain, (list, tuple)) or not chain:
        raise ConfigError(
            f"{name}: [tune] chain",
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
