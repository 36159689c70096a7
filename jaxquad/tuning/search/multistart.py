"""``multistart``: K gradient starts at once (:mod:`jaxquad.tuning.multistart`), the initial
gains and the best of a scrambled Sobol screen of the box; also the polish of
``cmaes-gradient`` (:mod:`jaxquad.tuning.search.cmaes_gradient`), started elsewhere.

Each iteration's K rows are the K starts' iterates (``start`` 0 .. K - 1), each with its
smooth-law objective, its true-law objective on the fixed training plants and its gradient
norm; the loop scores all K on the validation plants in one batch and chooses the (start,
iteration) of least ``val_score``; every start then takes its own optax step (a start
whose gradient is not finite stays where it is).
"""

from __future__ import annotations

import math
import warnings

import jax.numpy as jnp
import numpy as np

from jaxquad import portable
from jaxquad.spec.tune import TuneSpec
from jaxquad.tuning import multistart as ms
from jaxquad.tuning.objective import draw_plants, evaluate, initial_log_gains
from jaxquad.tuning.result import eps_at
from jaxquad.tuning.search.base import Row, Search, Told


def make(spec: TuneSpec, devices, progress, seed_shift: int = 0) -> StartsSearch:
    """The ``multistart`` search of ``spec`` (the registry's factory): its starts the
    initial gains and the best of a Sobol screen (:func:`screened_starts`)."""

    def screen(nested) -> tuple[np.ndarray, int]:
        return screened_starts(spec, devices, progress, seed_shift)

    return StartsSearch(spec, devices, progress, "multistart", screen)


class StartsSearch(Search):
    """K starts moved together. ``first(nested)``: a fresh run's (K, G) starting log-gains
    and the rollouts spent finding them (``nested``: :meth:`Search.start`'s)."""

    def __init__(self, spec: TuneSpec, devices, progress, name: str, first):
        o = spec.options
        super().__init__(name, patience=o.patience)
        self.spec, self.progress, self.first = spec, progress, first
        self.loop = ms.starts_loop(spec, devices, o.sensitivities)
        self.starts = None  # multistart.Starts: start() or load()
        self.start0 = None  # (G,) start 0's first log-gains: the fallback
        self._now = None

    def start(self, nested) -> int:
        theta, rollouts = self.first(nested)
        self.starts = ms.initial_starts(self.loop.optimiser, theta, self.loop.dtype)
        self.start0 = np.asarray(theta[0], float).tolist()
        return rollouts

    def done(self, k: int, room) -> bool:
        return k >= self.spec.options.steps

    def ask(self, room) -> np.ndarray:
        return np.asarray(self.starts.theta, float)

    def tell(self, k: int, candidates: np.ndarray) -> Told:
        loop, spec, o = self.loop, self.spec, self.spec.options
        P = spec.sweep.samples
        plants = loop.judge
        if o.resample:
            drawn = draw_plants(spec, P, spec.sweep.seed + 1000 + k)
            plants = {key: jnp.asarray(v, loop.dtype) for key, v in drawn.items()}
        # an uncommitted copy: the step leaves the iterate on the batch's devices, a
        # sharding the first call did not see, which would compile the program again
        theta = jnp.asarray(np.asarray(self.starts.theta), loop.dtype)
        e = jnp.asarray(eps_at(o, k), loop.dtype)
        values, grad, masked_plants = loop.value_and_grad(theta, plants, e)
        K = theta.shape[0]
        spent = K * P
        if loop.reuse_value:
            true = values
        else:
            true = loop.true_objective(theta, loop.judge, e)
            spent += K * P
        values, grad, true = np.asarray(values), np.asarray(grad), np.asarray(true, float)
        masked_plants = np.asarray(masked_plants)
        finite = np.isfinite(grad).all(axis=1) & np.isfinite(values)
        norms = np.sqrt(np.sum(np.where(np.isfinite(grad), grad, 0.0) ** 2, axis=1))
        rows = []
        for s in range(K):
            current = np.asarray(self.starts.theta[s], float)
            entry = {
                "step": k,
                "start": s,
                "objective": float(values[s]),
                "true_objective": float(true[s]),
                "grad_norm": float(norms[s]) if finite[s] else math.inf,
                "eps": eps_at(o, k),
                "gains": portable.exp(current).tolist(),
                "step_scale": 1.0,
                "masked": int(masked_plants[s]),
            }
            rows.append(Row(current, entry))
        self._now = (theta, np.where(finite[:, None], grad, 0.0), finite)
        return Told(rows, spent)

    def advance(self, k: int) -> None:
        theta, grad, finite = self._now
        ms._step(self.loop, self.starts, theta, grad, finite)

    def fallback(self) -> np.ndarray:
        return np.asarray(self.start0, float)

    def line(self, k: int, entries: list) -> str:
        """Every start's ``val_score``, the best marked."""
        val = [e["val_score"] for e in entries]
        best = int(np.nanargmin(np.where(np.isfinite(val), val, np.inf)))
        listed = "  ".join(f"{'*' if s == best else ''}{v:.5g}" for s, v in enumerate(val))
        return f"step {k:3d}  validation per start: {listed}  (* best: start {best})"

    def state(self) -> dict:
        return dict(theta=self.starts.theta, state=self.starts.state, start0=self.start0)

    def templates(self) -> dict:
        K = self.spec.options.starts
        t = ms.initial_starts(
            self.loop.optimiser, np.zeros((K, len(self.spec.keys))), self.loop.dtype
        )
        return dict(theta=t.theta, state=t.state)

    def load(self, state: dict) -> None:
        self.starts = ms.Starts(state["theta"], state["state"])
        self.start0 = state["start0"]


def screened_starts(
    spec: TuneSpec, devices, progress, seed_shift: int = 0
) -> tuple[np.ndarray, int]:
    """(K, G) log-gains: the initial gains and the K - 1 best of a scrambled Sobol screen of
    the box (``init_candidates`` candidates, 0: 8 per start), true law, training plants;
    and the screen's rollouts."""
    from scipy.stats import qmc

    o = spec.options
    K = o.starts
    n = o.init_candidates or 8 * K
    train = draw_plants(spec, spec.sweep.samples, spec.sweep.seed)
    g0 = initial_log_gains(spec)
    box = math.log(o.random_search_box)
    with warnings.catch_warnings():  # a screen of any size, not only a power of 2
        warnings.simplefilter("ignore", UserWarning)
        u = qmc.Sobol(len(g0), scramble=True, seed=spec.sweep.seed + 5 + seed_shift)
        u = u.random(n)
    theta = g0 + box * (2.0 * u - 1.0)
    values = evaluate(spec, portable.exp(theta), train, devices=devices)
    order = np.argsort(np.where(np.isfinite(values), values, np.inf), kind="stable")
    starts = np.vstack([g0[None], theta[order[: K - 1]]])
    if progress:
        progress(
            f"multistart: {K} starts, the initial gains and the best {K - 1} of {n} "
            f"screened ({values[order[0]]:.5g} the best screened)"
        )
    return starts, n * spec.sweep.samples
