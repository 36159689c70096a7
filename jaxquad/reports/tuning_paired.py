"""The tuning report's paired comparisons and seeds: the table of the tuned gains against
every other gain set on the same held-out plants (:func:`paired_lines`, from
:attr:`~jaxquad.tuning.heldout.Comparison.paired`), the positive verdict with its pairs
(:func:`verdict_line`), and what each row of the held-out table is as a sample of its search
(:func:`seeds_cell`: one seed, or every seed's spread, from
:attr:`~jaxquad.tuning.heldout.Comparison.seed_spread`)."""

from __future__ import annotations

import statistics

from jaxquad import paired
from jaxquad.tuning.heldout import Comparison
from jaxquad.tuning.pairs import from_row, lookup


def _plants(comparison: Comparison) -> int:
    per = comparison.heldout_per_plant
    return len(per[0]) if per else 0


def paired_lines(comparison: Comparison) -> list[str]:
    """The section ``## Paired comparisons`` (empty for a comparison without pairs)."""
    if not comparison.paired:
        return []
    n = _plants(comparison)
    name = comparison.paired[0]["statistic"]
    lines = [
        "## Paired comparisons",
        "",
        f"Every gain set flew the same {n} held-out plants (true law). Each row: the tuned "
        f"gains' held-out {name} over that set's, with its 95 % percentile-bootstrap "
        f"interval over the plants (paired: a resample draws plants with both sets' values; "
        f"{paired.RESAMPLES} resamples, the statistic recomputed in each) and its verdict: "
        "better (the interval lies below 1), worse (above 1) or not distinguishable (it "
        "covers 1).",
        "",
        f"| tuned gains against | ratio of held-out {name} | 95 % CI | verdict |",
        "|---|---|---|---|",
    ]
    for row in comparison.paired:
        lo, hi = row["ci95"]
        lines.append(
            f"| {row['baseline']} | {row['ratio']:.4g} | {lo:.4g}-{hi:.4g} | {row['verdict']} |"
        )
    return [*lines, ""]


def verdict_line(comparison: Comparison) -> str:
    """The positive verdict (no warnings): the tuned gains beat the initial gains and random
    search at the same budget, each with its paired interval."""
    n = _plants(comparison)
    parts = []
    for label in comparison.labels[0:1] + comparison.labels[2:3]:
        row = lookup(comparison.paired, label)
        if row is not None:
            parts.append(f"against {label}: {from_row(row, n).text()}")
    tail = f" ({'; '.join(parts)})" if parts else ""
    return (
        "Verdict: the tuned gains beat the initial gains and random search with the same "
        f"rollout budget on the held-out plants (true law, paired){tail}."
    )


def seeds_cell(comparison: Comparison, label: str) -> str:
    """The held-out table's ``seeds`` cell of a row: ``-`` (not a stochastic search),
    ``one seed``, or ``K seeds: lo-hi (median m)`` of the held-out objective."""
    values = comparison.seed_spread.get(label)
    if not values:
        return "-"
    if len(values) == 1:
        return "one seed"
    return (
        f"{len(values)} seeds: {min(values):.5g}-{max(values):.5g} "
        f"(median {statistics.median(values):.5g})"
    )


def seeds_note(comparison: Comparison) -> str:
    """The sentence under the held-out table on what its ``seeds`` column says."""
    k = comparison.seeds
    if k == 1:
        return (
            "Seeds: each row marked `one seed` is a single run of a stochastic search (its "
            "held-out objective varies with the seed; `jaxquad tune --seeds K` runs K "
            "seeds and gives their spread); `-`: no random draw."
        )
    return (
        f"Seeds: every stochastic search ran {k} seeds; the row and its paired comparison "
        "are the first seed's, the seeds column gives every seed's held-out objective "
        "(range and median); `-`: no random draw."
    )
