"""The tuning methods of ``[tune] method``, each a search of its own module
(:mod:`jaxquad.tuning.search`) that :func:`jaxquad.tuning.loop.run` runs alike:

* ``gradient``: one start (:mod:`~jaxquad.tuning.search.gradient`: backtracking, min-max);
* ``multistart``: ``starts`` gradient starts at once (:mod:`~jaxquad.tuning.search.
  multistart`), the initial gains and the best of a quasi-random (scrambled Sobol) screen
  of the box;
* ``cmaes``: CMA-ES alone on the training plants (:mod:`~jaxquad.tuning.search.cmaes`,
  ``global_rollouts`` rollouts, the baseline's settings and seed);
* ``sep-cmaes``: the same run with sep-CMA-ES, whose covariance is diagonal (fewer
  parameters to adapt; ahead where the objective is nearly a sum over the channels);
* ``cmaes-gradient``: that CMA-ES run, then its ``starts`` best distinct candidates polished
  by the multi-start gradient (:mod:`~jaxquad.tuning.search.cmaes_gradient`); the result
  itself is start 0, so the result is never worse on the validation plants than the CMA-ES
  run alone;
* ``tpe-cmaes``: TPE (optuna) for half of ``global_rollouts`` over the whole box, then
  CMA-ES started at TPE's result with a step of an eighth of the box (ln(box) / 8) for the
  rest (:mod:`~jaxquad.tuning.search.tpe_cmaes`).

Every method judges its candidates with the TRUE law on the fixed training plants (the
plants every baseline is judged on); the loop chooses its result and stops early on the
fixed validation plants (:mod:`jaxquad.tuning.validation`), and its rollouts and wall time
cover every phase (the global search's included). A new method: a module in
``tuning/search/`` with a factory ``make(spec, devices, progress, seed_shift)`` returning a
:class:`~jaxquad.tuning.search.base.Search`, and its entry in :data:`FACTORIES`.
"""

from __future__ import annotations

from jaxquad.spec.tune_options import Method
from jaxquad.tuning.search import cmaes, cmaes_gradient, gradient, multistart, tpe_cmaes
from jaxquad.tuning.search.batches import search_budget

#: The seed offset of the methods' CMA-ES run (the 10x baseline's: the same search, so
#: that baseline continues where ``cmaes`` stops).
CMAES_SEED = 10
#: The seed offsets of ``tpe-cmaes``'s two searches (no baseline's).
TPE_CMAES_SEEDS = (16, 17)


def _cmaes(spec, devices, progress, seed_shift: int = 0):
    return cmaes.make(spec, devices, progress, seed_shift, CMAES_SEED)


def _cmaes_gradient(spec, devices, progress, seed_shift: int = 0):
    return cmaes_gradient.make(spec, devices, progress, seed_shift, CMAES_SEED)


def _tpe_cmaes(spec, devices, progress, seed_shift: int = 0):
    return tpe_cmaes.make(spec, devices, progress, seed_shift, TPE_CMAES_SEEDS)


#: ``[tune] method`` -> the factory of its search, ``(spec, devices, progress, seed_shift)
#: -> Search`` (the seed offsets read when it is called).
FACTORIES = {
    Method.GRADIENT: gradient.make,
    Method.MULTISTART: multistart.make,
    Method.CMAES: _cmaes,
    Method.SEP_CMAES: _cmaes,
    Method.CMAES_GRADIENT: _cmaes_gradient,
    Method.TPE_CMAES: _tpe_cmaes,
}

__all__ = ["CMAES_SEED", "FACTORIES", "TPE_CMAES_SEEDS", "search_budget"]
