"""Replays of a sweep's best and worst variants: their trajectories drawn from the table.

``[report] replay = N`` in a spec: the N best variants by the report index (not diverged) and
the N worst (diverged first, earliest first, then the largest index) are simulated again with
their own values and PRNG key (the same results as in the table) and drawn as
``replay_best_<i>.png`` and ``replay_worst_<i>.png``; ``summary.md`` lists them with the
``jaxquad simulate`` line that replays each.
"""

from __future__ import annotations

import dataclasses
import os

import jax
import numpy as np
import pandas as pd

from jaxquad.physics.param_keys import with_values
from jaxquad.reports.plotting import failure_of, plot_rollout, record_every_for
from jaxquad.reports.simulate_line import simulate_line
from jaxquad.reports.sweep_stats import worst_variants
from jaxquad.sim.batch import simulate_batch
from jaxquad.spec.sweep import SweepSpec
from jaxquad.spec.values import STATIC_AXES, public_key

#: Most control samples a replay keeps (decimated beyond: plotting.record_every_for).
_MAX_SAMPLES = 20_000


def replay_names(n: int, position: bool = False) -> list[str]:
    """The file names ``[report] replay = n`` may write (with ``position``, the path figures
    too)."""
    stems = [f"replay_{kind}_{i}" for kind in ("best", "worst") for i in range(1, n + 1)]
    return [f"{s}{tail}.png" for s in stems for tail in ("", "_path")[: 1 + position]]


def picked_variants(df: pd.DataFrame, index: str, n: int) -> dict[str, pd.DataFrame]:
    """The ``n`` best rows by ``index`` (not diverged) and the ``n`` worst
    (:func:`~jaxquad.reports.sweep_stats.worst_variants`)."""
    alive = df.loc[~df["diverged"].astype(bool)]
    return {"best": alive.nsmallest(n, index), "worst": worst_variants(df, index, n)}


def replay(spec: SweepSpec, row: pd.Series):
    """Simulate the variant of table row ``row`` again (its values, its noise key) with its
    trajectory recorded; returns the one-variant :class:`~jaxquad.sim.result.Result`."""
    static = {k: row[k] for k in spec.varied if k in STATIC_AXES}
    settings = spec.settings_for(static)
    settings = dataclasses.replace(
        settings, record_every=record_every_for(settings.n_ctrl, _MAX_SAMPLES)
    )
    leaves = {k: np.array([float(row[public_key(k)])]) for k in spec.varied if k not in STATIC_AXES}
    if not leaves:  # only static axes vary: override a leaf with its own value
        leaves = {"plant.m": np.array([float(spec.base.plant.m)])}
    return simulate_batch(
        leaves,
        spec.base,
        settings,
        seed=spec.seed,
        variant_index=np.array([int(row["variant"])]),
    )


def command_line(spec: SweepSpec, row: pd.Series) -> str:
    """The ``jaxquad simulate`` line that flies the variant of ``row`` again, alone
    (:func:`~jaxquad.reports.simulate_line.simulate_line`: the spec's vehicle, every leaf
    that differs from it, the settings with the row's static axes, its seed and variant
    where the run draws noise or turbulence), judged with the report's tolerances (so its
    exit status says what the table does)."""
    s = spec.settings_for({k: row[k] for k in spec.varied if k in STATIC_AXES})
    values = {k: float(row[public_key(k)]) for k in spec.varied if k not in STATIC_AXES}
    return simulate_line(
        s,
        with_values(spec.base, values),
        spec.vehicle,
        spec.report.tolerance,
        seed=spec.seed,
        variant=int(row["variant"]),
    )


def write_replays(df: pd.DataFrame, spec: SweepSpec, out: str) -> list[str]:
    """Draw the replays of ``[report] replay`` into ``out``; returns summary lines."""
    n = spec.report.replay
    if not n:
        return []
    lines = [f"## Replays of the best and worst variants by `{spec.report.index}`", ""]
    for kind, rows in picked_variants(df, spec.report.index, n).items():
        for i, (_, row) in enumerate(rows.iterrows(), start=1):
            name = f"replay_{kind}_{i}.png"
            result = replay(spec, row)
            traj = type(result.trajectory)(*(_first(v) for v in result.trajectory))
            title = f"{spec.name}: {kind} {i}, variant {int(row['variant'])}"
            plot_rollout(traj, os.path.join(out, name), title=title, failure=failure_of(row))
            lines += [f"* {kind} {i}: variant {int(row['variant'])}, `{command_line(spec, row)}`",
                      f"  ![{name}]({name})"]  # fmt: skip
    return lines + [""]


def _first(tree):
    """Variant 0 of a batched (1, n) trajectory leaf tree, as (n,) arrays."""
    return None if tree is None else jax.tree.map(lambda a: np.asarray(a)[0], tree)
