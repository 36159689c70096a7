"""A sweep's chunks: the plan (fixed-size chunks of the variant table, never mixing values of
a static axis) and one chunk simulated into its result rows.

Every chunk has the same size (the last is padded by repeating its final variant, and the
padding dropped), so one compiled function serves the whole sweep and peak memory depends on
the chunk size, never on the number of variants. A variant's measurement-noise key depends
only on the seed and its global index, so results do not depend on chunking."""

from __future__ import annotations

import numpy as np
import pandas as pd

from jaxquad.physics.param_keys import get, with_values
from jaxquad.sim import failure
from jaxquad.sim.batch import padded_rows, simulate_batch
from jaxquad.sim.convergence import outcome_columns
from jaxquad.spec.sweep import SweepSpec
from jaxquad.spec.values import public_key

#: Short labels of the failure codes for the table's ``reason`` column.
REASON_LABELS = {int(r): r.label for r in failure.Reason}


def chunk_plan(spec: SweepSpec, table: pd.DataFrame, chunk: int) -> list[np.ndarray]:
    """Row positions of every chunk. Chunks never mix values of a static axis
    (``settings.dt_ctrl``): variants are grouped by them first, in order of appearance."""
    static = spec.varied_static
    groups = (
        [np.arange(len(table))]
        if not static
        else [idx for _, idx in table.groupby(static, sort=False).indices.items()]
    )
    plan = []
    for idx in groups:
        plan += [idx[i : i + chunk] for i in range(0, len(idx), chunk)]
    return plan


#: The leaf a chunk is batched over when only static axes (controller, sample time) vary:
#: held at its base value, so every row flies the base vehicle.
BATCHED_LEAF = "plant.m"


def run_chunk(spec: SweepSpec, rows: pd.DataFrame, chunk: int, sharding=None) -> pd.DataFrame:
    """Simulate one chunk of variant rows (padded to ``chunk``) and return its result rows."""
    n = len(rows)
    pad = padded_rows(n, chunk)
    overrides = {k: rows[k].to_numpy(float)[pad] for k in spec.varied_leaves}
    if not overrides:  # only static axes vary: every row flies the base vehicle, batched
        overrides = {BATCHED_LEAF: np.full(len(pad), float(get(spec.base, BATCHED_LEAF)))}
    settings = spec.settings_for({k: rows[k].iloc[0] for k in spec.varied_static})
    variant = rows["variant"].to_numpy()[pad]
    result = simulate_batch(
        overrides, spec.base, settings, seed=spec.seed, variant_index=variant, sharding=sharding
    )
    cols = result.columns()
    if settings.stability:
        from jaxquad.stability.a_priori import a_priori_range

        full = with_values(spec.base, {k: np.asarray(v) for k, v in overrides.items()})
        cols.update(result.stability_columns(full.gains, settings.stability_q))
        # a-priori bounds need bounds on the references' derivatives: derived for attitude,
        # hover and step (not for the command filter of position references, nor for the
        # literal helix modes, which leave the box at once)
        derived = settings.reference in ("attitude", "hover", "step")
        for ch, cond in (
            a_priori_range(
                full, settings.controller, settings.reference, spec.box, q=settings.stability_q
            )
            if derived
            else {}
        ).items():
            cols[f"{ch}.apriori.cond_holds"] = cond.pop("holds")
            cols.update({f"{ch}.apriori.{k}": v for k, v in cond.items()})
    cols = {k: np.broadcast_to(v, (chunk,))[:n] for k, v in cols.items()}
    cols["reason"] = np.array(
        [failure.label(c, m) for c, m in zip(cols["reason"], cols.pop("nonfinite"))]
    )
    cols.update(outcome_columns(cols, spec.report.tolerance, spec.report.position_tolerance))
    out = rows.rename(columns={k: public_key(k) for k in spec.varied}).reset_index(drop=True)
    out["seed"] = spec.seed
    return pd.concat([out, pd.DataFrame(cols)], axis=1)
