"""How a sweep's flights ended, and what the sample allows one to infer from it.

Every flight is exactly one outcome (:data:`jaxquad.sim.convergence.OUTCOMES`); a flight
*fails* when it does not converge, and divergence is one of the ways it fails. A rate, its
95 % Wilson interval and a Clopper-Pearson certificate are statements about a probability
distribution, so they are given only over rows that are draws from one:

* ``random`` Monte Carlo: independent draws, the interval and the bound hold as stated;
* ``sobol`` or ``lhs``: each point has the stated distribution but the points are not
  independent (a design that spreads them out); the binomial interval is then an
  approximation (usually conservative for a smooth failure region) and the summary says so;
* a grid crossed with Monte Carlo: per grid cell, over that cell's draws, with its n;
* a pure grid: chosen values, not draws: counts and shares, and a line saying why there is
  no certificate.

With ``sensitivity = true`` only the Saltelli design's A rows are independent draws (the
B rows are another sample, the AB rows recombine both): certificates are over the A rows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from jaxquad.sim.convergence import OUTCOMES, outcome_columns
from jaxquad.spec.sweep import SweepSpec
from jaxquad.spec.values import public_key
from jaxquad.studies.certify import clopper_pearson_upper, wilson_interval

#: Confidence of the one-sided Clopper-Pearson certificate a summary prints.
CERTIFICATE_CONFIDENCE = 0.99
#: The samplers whose points are independent draws.
INDEPENDENT_SAMPLERS = ("random",)


def with_outcomes(df: pd.DataFrame, report) -> pd.DataFrame:
    """``df`` with the outcome columns (``outcome``, ``converged``, ``lost``, ``t_lost``) at
    the report's tolerances: the table's own where it has them (every table jaxquad writes),
    else computed (a table written before the columns existed)."""
    if "outcome" in df:
        return df
    cols = outcome_columns(df, report.tolerance, report.position_tolerance)
    return df.assign(**cols)


@dataclass(frozen=True)
class Basis:
    """What a sweep's rows are as a sample, for the statements a summary may make.

    Attributes:
        kind: ``"draws"`` (independent Monte Carlo draws), ``"design"`` (Sobol or LHS
            points), ``"cells"`` (a grid crossed with Monte Carlo: draws within each cell)
            or ``"grid"`` (no draws).
        rows: boolean mask of the rows a rate is estimated over (the Saltelli A rows with
            ``sensitivity = true``; every row otherwise).
        caveat: one sentence on what the interval and bound assume ("" for independent draws
            over the whole table).
    """

    kind: str
    rows: np.ndarray
    caveat: str


def sample_basis(spec: SweepSpec, df: pd.DataFrame) -> Basis:
    """The :class:`Basis` of ``df`` under ``spec`` (module docstring)."""
    rows = np.ones(len(df), bool)
    caveat = ""
    if spec.sensitivity and "design" in df:
        rows = (df["design"] == "A").to_numpy()
        caveat = (
            "they are over the Saltelli design's A rows only (the B and AB rows reuse or "
            "recombine their draws)"
        )
    if not spec.mc:
        return Basis("grid", rows, "")
    if spec.sampler not in INDEPENDENT_SAMPLERS:
        design = (
            f"the `{spec.sampler}` points each follow the Monte Carlo distribution but are not "
            "independent draws (a space-filling design): the binomial interval and bound "
            "assume independence and are approximate here (usually conservative)"
        )
        caveat = f"{caveat}; {design}" if caveat else design
        return Basis("cells" if spec.grid else "design", rows, caveat)
    return Basis("cells" if spec.grid else "draws", rows, caveat)


def rate_row(outcome: pd.Series) -> dict:
    """Counts of each outcome, the share not converged, its 95 % Wilson interval and the
    one-sided Clopper-Pearson bound at :data:`CERTIFICATE_CONFIDENCE`, of one set of
    flights (``outcome``: their outcome labels)."""
    n = len(outcome)
    counts = {o: int((outcome == o).sum()) for o in OUTCOMES}
    k = n - counts["converged"]
    lo, hi = wilson_interval(k, n)
    return {
        "n": n,
        **counts,
        "not_converged": k,
        "share_not_converged": k / n if n else np.nan,
        "ci95_lo": lo,
        "ci95_hi": hi,
        "bound99": clopper_pearson_upper(k, n, CERTIFICATE_CONFIDENCE) if n else 1.0,
        "bound99_diverged": (
            clopper_pearson_upper(counts["diverged"], n, CERTIFICATE_CONFIDENCE) if n else 1.0
        ),
    }


def headline_lines(df: pd.DataFrame, spec: SweepSpec) -> list[str]:
    """The Outcome section's first lines: how many did not converge and in which way, then
    what the sample allows: an interval and a certificate over draws, per-cell ones over a
    grid crossed with Monte Carlo (the worst cell named), or the line saying why a pure grid
    gets none."""
    df = with_outcomes(df, spec.report)
    basis = sample_basis(spec, df)
    whole = rate_row(df["outcome"])
    n = whole["n"]
    lines = [
        f"* not converged: {whole['not_converged']} of {n} = {_share(whole['not_converged'], n)}"
        f" (diverged {whole['diverged']}, lost {whole['lost']}, unsettled "
        f"{whole['unsettled']}; converged {whole['converged']})",
    ]
    if basis.kind == "grid":
        return lines + [
            "* no interval and no certificate: these variants are a grid of chosen values, "
            "not random draws from a distribution, so they estimate no probability of failure "
            "(add a `[montecarlo]` section to draw plants and get one)",
        ]
    if basis.kind == "cells":
        cells = cell_rates(df, spec)
        worst = cells.sort_values(["bound99", "share_not_converged"]).iloc[-1]
        where = ", ".join(f"`{a}` = {_value(worst[a])}" for a in _axes(spec))
        lines += [
            f"* no certificate over the whole table: its {len(cells)} grid cells are chosen "
            f"values, not draws; per cell, over its {int(worst['n'])} Monte Carlo draws"
            + (f" ({basis.caveat})" if basis.caveat else "")
            + ": each cell's share not converged, 95 % Wilson interval and 99 % bound are in "
            "the per-cell table (`cells.csv`)",
            f"* the weakest cell, {where}: not converged {int(worst['not_converged'])} of "
            f"{int(worst['n'])} (95 % Wilson interval [{worst['ci95_lo']:.2%}, "
            f"{worst['ci95_hi']:.2%}]); with 99 % confidence P(not converged) <= "
            f"{worst['bound99']:.3g} there",
        ]
        return lines
    sub = rate_row(df.loc[basis.rows, "outcome"]) if not basis.rows.all() else whole
    over = (
        f"over {sub['n']} {'independent draws' if basis.kind == 'draws' else 'points'} of the "
        "Monte Carlo distribution above"
    )
    lines += [
        f"* 95 % Wilson interval of P(not converged) {over}: [{sub['ci95_lo']:.2%}, "
        f"{sub['ci95_hi']:.2%}]",
        f"* certificate: with 99 % confidence, P(not converged) <= {sub['bound99']:.3g} and "
        f"P(diverged) <= {sub['bound99_diverged']:.3g} for a plant drawn from that "
        "distribution (exact one-sided Clopper-Pearson bound; `jaxquad plan` gives the "
        "samples a target needs)",
    ]
    if basis.caveat:
        lines.append(f"* what the interval and the bound assume: {basis.caveat}")
    return lines


def cell_rates(df: pd.DataFrame, spec: SweepSpec) -> pd.DataFrame:
    """Per grid cell (a grid crossed with Monte Carlo): the grid values, then
    :func:`rate_row` over the cell's draws (the Saltelli A rows with ``sensitivity``)."""
    df = with_outcomes(df, spec.report)
    rows = sample_basis(spec, df).rows
    out = []
    for cell, g in df.loc[rows].groupby("cell", sort=True):
        out.append(
            {**{a: g[a].iloc[0] for a in _axes(spec)}, "cell": cell, **rate_row(g["outcome"])}
        )
    return pd.DataFrame(out)


def _axes(spec: SweepSpec) -> list[str]:
    return [public_key(k) for k in spec.grid]


def _value(v) -> str:
    return str(v) if isinstance(v, str) else f"{v:.4g}"


def _share(k: int, n: int) -> str:
    return f"{k / n:.2%}" if n else "-"
