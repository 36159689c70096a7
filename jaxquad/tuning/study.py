"""A tuning as a study: where the optimiser loop stands between iterations
(:class:`Position`), saved to and restored from one ``.npz`` file bit for bit
(:func:`save_position`, :func:`load_position`), and the history table of one row per
iteration and start (:func:`history_table`, ``OUT/history.parquet``).

The loop (:func:`jaxquad.tuning.loop.run`) hands a :class:`Position` to its ``study``
after every iteration; :mod:`jaxquad.runs.tune` writes it into the study folder. What is
saved is everything the next iteration reads: the loop's choice, patience and budget, the
search's state (:meth:`jaxquad.tuning.search.base.Search.state`: an iterate and its
optimiser state, a sampler's replay), the rollouts and wall time so far, the history,
whether the run has ended, and with ``[tune] adversary`` the pool of adversarial plants and
the rounds. The training
plants of iteration k are drawn from the seed ``seed + 1000 + k`` (no random state to
save), so a run resumed after iteration k continues exactly as if it had not stopped.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd

from jaxquad.spec.values import public_key

#: Layout of the saved position (a resume refuses another).
FORMAT = "jaxquad-tune-state/1"
#: The first columns of ``history.parquet`` (then ``gains.<ch>.<name>``, then the rest).
HEAD = ("iteration", "start")
TAIL = (
    "objective",
    "true_score",
    "val_score",
    "rollouts",
    "wall_s",
    "grad_norm",
    "masked",
    "eps",
    "step_scale",
)


@dataclass
class Position:
    """Where a tuning stands after ``next`` iterations.

    Attributes:
        search: the loop's state (:func:`jaxquad.tuning.loop.run`: its choice, patience
            and budget, and the search's ``state()`` under ``search.<name>``).
        rollouts: rollouts spent so far (the multi-start's included).
        history: the loop's history entries (:class:`~jaxquad.tuning.loop.TuneResult`).
        next: the iteration to run next (iterations done).
        done: whether the run has ended (early stop, its steps or its budget).
        wall_s: wall time so far [s] (every session's, compilation included).
        marks: (rollouts, wall_s) after each iteration, for the history table.
    """

    search: Any
    rollouts: int
    history: list
    next: int = 0
    done: bool = False
    wall_s: float = 0.0
    marks: list = field(default_factory=list)


def json_default(x):
    """numpy values as JSON (arrays as lists): ``json.dump``'s ``default`` for the tuning's
    files (tuning.json, the resume state's metadata)."""
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(f"not JSON: {type(x).__name__}")


def _split(search) -> tuple[dict, dict]:
    """(plain JSON values, {name: leaves}) of the loop's state (a dict, or a dataclass's
    fields; pytrees as leaf arrays)."""
    if isinstance(search, dict):
        items = search.items()
    else:
        items = ((f.name, getattr(search, f.name)) for f in dataclasses.fields(search))
    scalars, trees = {}, {}
    for name, v in items:
        if v is None or isinstance(v, (int, float, str, list, dict)):
            scalars[name] = v
        else:
            trees[name] = [np.asarray(leaf) for leaf in jax.tree.leaves(v)]
    return scalars, trees


def save_position(path: str, position: Position, game=None) -> None:
    """Write ``position`` (and the adversary's pool and rounds) to ``path`` (an .npz)."""
    scalars, trees = _split(position.search)
    meta = {
        "format": FORMAT,
        "scalars": scalars,
        "trees": {k: len(v) for k, v in trees.items()},
        "rollouts": position.rollouts,
        "history": position.history,
        "next": position.next,
        "done": position.done,
        "wall_s": position.wall_s,
        "marks": position.marks,
    }
    arrays = {f"{k}/{i}": leaf for k, leaves in trees.items() for i, leaf in enumerate(leaves)}
    if game is not None:
        meta["rounds"] = [dataclasses.asdict(r) for r in game.rounds]
        arrays["pool_u"] = np.asarray(game.pool_u)
    text = json.dumps(meta, default=json_default)
    with open(path, "wb") as fh:
        np.savez(fh, meta=np.array(text), **arrays)


def load_position(path: str, templates: dict, make_search, game=None) -> Position:
    """The :class:`Position` :func:`save_position` wrote. ``templates``: {field: a pytree of
    that field's structure} (the optimiser state's, the iterate's); ``make_search``: the
    search state's class (or ``dict``); ``game``: the adversary, whose pool and rounds are
    restored."""
    from jaxquad.tuning.adversary import Round

    with np.load(path, allow_pickle=False) as data:
        meta = json.loads(str(data["meta"]))
        if meta.get("format") != FORMAT:
            raise ValueError(f"{path}: not a saved tuning ({FORMAT})")
        values = dict(meta["scalars"])
        for name, n in meta["trees"].items():
            leaves = [jnp.asarray(data[f"{name}/{i}"]) for i in range(n)]
            treedef = jax.tree.structure(templates[name])
            values[name] = jax.tree.unflatten(treedef, leaves)
        if game is not None:
            game.pool_u = np.asarray(data["pool_u"])
            game.rounds = [
                Round(
                    **{
                        **d,
                        "seeds": np.asarray(d["seeds"]),
                        "seed_J": np.asarray(d["seed_J"]),
                        "found": {k: np.asarray(v) for k, v in d["found"].items()},
                        "found_J": np.asarray(d["found_J"]),
                    }
                )
                for d in meta["rounds"]
            ]
    return Position(
        search=make_search(**values),
        rollouts=meta["rollouts"],
        history=meta["history"],
        next=meta["next"],
        done=meta["done"],
        wall_s=meta["wall_s"],
        marks=[tuple(m) for m in meta["marks"]],
    )


def history_table(keys: list, position: Position) -> pd.DataFrame:
    """One row per iteration and start: ``iteration``, ``start`` (0 .. K - 1; 0: one start),
    the gains of the iterate as ``gains.<ch>.<name>`` (public names), ``objective``
    (training objective, smooth law), ``true_score`` (the iterate's true-law objective on
    the training plants), ``val_score`` (on the validation plants: the result is the row of
    least ``val_score``), ``rollouts`` and ``wall_s`` (cumulative), ``grad_norm`` (log-gain
    units), ``masked`` (training plants whose gradient was masked: diverged or not finite;
    null where no gradient was taken), ``eps``, ``step_scale``."""
    names = [public_key(k) for k in keys]
    rows = []
    for e, (rollouts, wall) in zip(position.history, position.marks):
        row = {"iteration": int(e["step"]), "start": int(e.get("start", 0))}
        row.update(zip(names, map(float, e["gains"])))
        row.update(
            objective=float(e["objective"]),
            true_score=float(e["true_objective"]),
            val_score=float(e.get("val_score", math.nan)),
            masked=e.get("masked"),
            rollouts=int(rollouts),
            wall_s=float(wall),
            grad_norm=float(e["grad_norm"]),
            eps=float(e["eps"]),
            step_scale=float(e["step_scale"]),
        )
        rows.append(row)
    columns = [*HEAD, *names, *TAIL]
    types = {"iteration": "int64", "start": "int64", "masked": "Int64"}
    return pd.DataFrame(rows, columns=columns).astype(types)
