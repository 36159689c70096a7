"""Turn a sweep spec into its table of variants (one row per rollout).

Grid axes combine as a Cartesian product (the first axis varies slowest). Monte Carlo fields
are drawn once, M plants, and the same M plants are flown in every grid cell (common random
numbers: cells differ only by what the grid changes). Uniform numbers in (0, 1) come from
numpy's PCG64 (``random``), a scrambled Sobol sequence or a Latin hypercube (scipy.stats.qmc),
all seeded by the spec's seed, and are mapped through each field's inverse CDF.

With ``sensitivity = true`` the M rows are Saltelli's design: matrices A and B (M rows each)
and, for every field i, A with its column i taken from B; the ``design`` column says which
(``A``, ``B``, ``AB0``, ``AB1``, ...), and :mod:`jaxquad.reports.sweep` feeds them to
``scipy.stats.sobol_indices``.
"""

from __future__ import annotations

import itertools

import numpy as np
import pandas as pd

from jaxquad.errors import ConfigError
from jaxquad.physics.param_keys import get, with_values
from jaxquad.physics.params import validate
from jaxquad.sim.features import check_horizon
from jaxquad.spec.sections import run_dtype
from jaxquad.spec.sweep import SweepSpec
from jaxquad.spec.values import public_key, reason, spec_error


def uniform_samples(n: int, d: int, sampler: str, seed: int) -> np.ndarray:
    """(n, d) numbers in (0, 1) from the named sampler."""
    if sampler == "random":
        u = np.random.default_rng(seed).random((n, d))
    else:
        from scipy.stats import qmc

        engine = (
            qmc.Sobol(d, scramble=True, seed=seed)
            if sampler == "sobol"
            else qmc.LatinHypercube(d, seed=seed)
        )
        u = engine.random(n)
    # keep away from 0 and 1, where unbounded inverse CDFs are infinite
    return np.clip(u, 1e-12, 1 - 1e-12)


def monte_carlo_rows(spec: SweepSpec) -> pd.DataFrame:
    """The M Monte Carlo plants (rows) with their ``sample`` number and ``design`` label."""
    if not spec.mc:
        return pd.DataFrame({"sample": [0], "design": ["-"]})
    d, m = len(spec.mc), spec.samples
    u = uniform_samples(m, 2 * d if spec.sensitivity else d, spec.sampler, spec.seed)
    blocks, labels = [u[:, :d]], ["A"] * m
    if spec.sensitivity:
        a, b = u[:, :d], u[:, d:]
        blocks.append(b)
        labels += ["B"] * m
        for i in range(d):
            ab = a.copy()
            ab[:, i] = b[:, i]
            blocks.append(ab)
            labels += [f"AB{i}"] * m
    u = np.concatenate(blocks)
    cols = {"sample": np.arange(len(u)), "design": labels}
    for i, dist in enumerate(spec.mc):
        values = dist.ppf(u[:, i])
        if dist.relative:
            values = values * float(get(spec.base, dist.key))
        cols[dist.key] = values
    return pd.DataFrame(cols)


def variant_table(spec: SweepSpec) -> pd.DataFrame:
    """Every variant of the spec: ``variant``, ``cell``, ``sample``, ``design`` and one column
    per varied key (canonical names, e.g. ``gains.z.lam``)."""
    mc = monte_carlo_rows(spec)
    if spec.grid:
        cells = list(itertools.product(*spec.grid.values()))
        grid = pd.DataFrame(cells, columns=list(spec.grid))
    else:
        grid = pd.DataFrame(index=[0])
    grid["cell"] = np.arange(len(grid))
    table = grid.merge(mc, how="cross")
    table.insert(0, "variant", np.arange(len(table)))
    return table


def check_variant_table(spec: SweepSpec, table: pd.DataFrame) -> None:
    """Refuse a drawn variant the runs would refuse: every value in the run's dtype (ranges,
    normal numbers, the payload's totals) and the horizon at every static setting. Called
    before the output folder is touched, so that a corrected spec is not "another spec"."""
    full = with_values(spec.base, {k: table[k].to_numpy(float) for k in spec.varied_leaves})
    static = spec.varied_static
    # a grid is a full product: every row's leaves are flown at every static value
    combos = table[static].drop_duplicates().to_dict("records") if static else [{}]
    try:
        validate(full, run_dtype(spec.settings))
    except ConfigError as exc:
        raise spec_error(spec.path, public_key(exc.field), reason(exc)) from None
    for combo in combos:
        try:
            # the delay line the study's latencies need may not fit a coarser sample time
            settings = spec.settings_for(combo)
        except ConfigError as exc:
            values = ", ".join(f"{k} = {v!r}" for k, v in combo.items())
            raise spec_error(spec.path, "[grid]", f"{values}: {exc}") from None
        try:
            check_horizon(full, settings)
        except ConfigError as exc:
            raise spec_error(spec.path, public_key(exc.field), reason(exc)) from None
