"""What a sweep summary may infer from its rows: a certificate only over random draws (per
cell over a grid crossed with Monte Carlo, none over a grid), every outcome counted in the
table and in the failure map, and a best variant on the grid's edge or without limits named.
Checked against closed forms (scipy.stats.beta's quantile), hand-made tables whose answer is
known, and a hold sweep's own summary."""

import os

import numpy as np
import pandas as pd
import pytest
from scipy.stats import beta

from jaxquad.reports.sweep_edges import edge_lines, grid_edges
from jaxquad.reports.sweep_figures import failure_cells
from jaxquad.reports.sweep_outcome import cell_rates, headline_lines, sample_basis
from jaxquad.spec.sweep import parse_spec


def _spec(tmp_path, raw):
    return parse_spec(raw, str(tmp_path / "s.toml"))


def _table(outcomes, **columns):
    n = len(outcomes)
    return pd.DataFrame(
        {
            "variant": np.arange(n),
            "outcome": outcomes,
            "converged": [o == "converged" for o in outcomes],
            "diverged": [o == "diverged" for o in outcomes],
            "lost": ["x" if o == "lost" else None for o in outcomes],
            "t_lost": [0.5 if o == "lost" else np.nan for o in outcomes],
            **columns,
        }
    )


GRID = {"grid": {"gains.z.lambda": [10.0, 30.0, 60.0], "gains.z.alpha": [0.5, 1.0]}}
MC = {
    "montecarlo": {
        "samples": 6,
        "sampler": "random",
        "fields": {"plant.m": {"dist": "uniform", "low": 0.4, "high": 0.6}},
    }
}


def test_a_grid_gets_counts_and_the_reason_it_has_no_certificate(tmp_path):
    spec = _spec(tmp_path, GRID)
    outcomes = ["converged", "lost", "diverged", "unsettled", "converged", "converged"]
    text = "\n".join(headline_lines(_table(outcomes), spec))
    assert "not converged: 3 of 6 = 50.00% (diverged 1, lost 1, unsettled 1; converged 3)" in text
    assert "no interval and no certificate" in text and "confidence" not in text
    assert sample_basis(spec, _table(outcomes)).kind == "grid"


@pytest.mark.parametrize("k", [0, 1, 4])
def test_monte_carlo_draws_get_the_clopper_pearson_bound_on_not_converging(tmp_path, k):
    spec = _spec(tmp_path, MC)
    n = 40
    # k lost flights, one of them counted diverged instead: divergence is one part of failing
    outcomes = ["lost"] * k + ["converged"] * (n - k)
    if k:
        outcomes[0] = "diverged"
    text = "\n".join(headline_lines(_table(outcomes), spec))
    bound = 1 - 0.01 ** (1 / n) if k == 0 else beta.ppf(0.99, k + 1, n - k)
    div = 1 if k else 0
    bound_div = 1 - 0.01 ** (1 / n) if div == 0 else beta.ppf(0.99, div + 1, n - div)
    assert f"P(not converged) <= {bound:.3g} and P(diverged) <= {bound_div:.3g}" in text
    assert "independent draws" in text and "no interval" not in text


def test_a_space_filling_design_says_what_its_bound_assumes(tmp_path):
    spec = _spec(
        tmp_path, {**MC, "montecarlo": {**MC["montecarlo"], "sampler": "sobol", "samples": 8}}
    )
    text = "\n".join(headline_lines(_table(["converged"] * 8), spec))
    assert "not independent draws" in text and "approximate" in text


def test_a_grid_crossed_with_monte_carlo_certifies_per_cell_and_names_the_weakest(tmp_path):
    spec = _spec(tmp_path, {"grid": {"gains.z.lambda": [10.0, 60.0]}, **MC})
    # cell 0: 0 of 6 failed; cell 1: 2 of 6 lost
    outcomes = ["converged"] * 6 + ["lost", "lost"] + ["converged"] * 4
    df = _table(outcomes, cell=[0] * 6 + [1] * 6, **{"gains.z.lambda": [10.0] * 6 + [60.0] * 6})
    cells = cell_rates(df, spec)
    assert list(cells["n"]) == [6, 6] and list(cells["not_converged"]) == [0, 2]
    assert cells["bound99"].tolist() == pytest.approx(
        [1 - 0.01 ** (1 / 6), beta.ppf(0.99, 3, 4)], rel=1e-9
    )
    text = "\n".join(headline_lines(df, spec))
    assert "no certificate over the whole table" in text
    assert "the weakest cell, `gains.z.lambda` = 60: not converged 2 of 6" in text
    assert f"P(not converged) <= {beta.ppf(0.99, 3, 4):.3g} there" in text


def test_the_failure_map_counts_every_outcome_and_names_the_dominant_one(tmp_path):
    spec = _spec(tmp_path, {**GRID, "report": {"axes": ["gains.z.lambda", "gains.z.alpha"]}})
    lam = [10.0, 10.0, 10.0, 30.0, 30.0, 30.0, 60.0, 60.0]
    alp = [0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 1.0, 1.0]
    outcomes = [
        "lost",
        "lost",
        "diverged",
        "converged",
        "converged",
        "unsettled",
        "converged",
        "converged",
    ]
    cells = failure_cells(
        _table(outcomes, **{"gains.z.lambda": lam, "gains.z.alpha": alp}),
        spec,
        "gains.z.lambda",
        "gains.z.alpha",
    ).set_index("gains.z.lambda")
    assert cells.loc[10.0, "share"] == 1.0 and cells.loc[10.0, "dominant"] == "lost"
    assert cells.loc[30.0, "share"] == pytest.approx(1 / 3)
    assert cells.loc[30.0, "dominant"] == "unsettled"
    assert cells.loc[60.0, "share"] == 0.0 and cells.loc[60.0, "dominant"] == ""


def test_a_best_variant_on_the_grid_edge_or_without_limits_is_named(tmp_path):
    spec = _spec(tmp_path, GRID)
    df = _table(
        ["converged"] * 3,
        **{"gains.z.lambda": [10.0, 30.0, 60.0], "gains.z.alpha": [1.0, 1.0, 0.5]},
        **{"z.ISE": [0.3, 0.1, 0.2], "peak_rpm": [9e3, 8e3, 7e3], "z.peak_u": [5.0, 6.0, 7.0]},
    )
    # variant 1 sits inside the lambda axis (10 < 30 < 60); alpha has two values: no edge
    assert grid_edges(df.iloc[1], spec) == []
    assert grid_edges(df.iloc[0], spec) == ["`gains.z.lambda` = 10 (the smallest of 3 values)"]
    text = "\n".join(edge_lines(df, spec, "z.ISE", df.iloc[1], df.iloc[0]))
    assert "best variant by" not in text.split("worst")[0]
    assert "the worst variant by `z.ISE` (variant 0) lies on the grid's edge" in text
    assert "rotors reached 8,000 rpm with no rotor-speed limit set" in text
    # the same best variant on the edge, and flown with limits: edge named, no limit line
    limited = _spec(tmp_path, {**GRID, "fixed": {"plant.w_max": 2000.0, "gains.z.u_max": 20.0}})
    text = "\n".join(edge_lines(df, limited, "z.ISE", df.iloc[2], None))
    assert "the best variant by `z.ISE` (variant 2) lies on the grid's edge" in text
    assert "unbounded" not in text


def test_a_best_variant_that_did_not_converge_points_to_the_best_converged(tmp_path):
    spec = _spec(tmp_path, GRID)
    df = _table(
        ["unsettled", "converged", "converged"],
        **{"gains.z.lambda": [30.0, 30.0, 30.0], "gains.z.alpha": [1.0, 1.0, 0.5]},
        **{
            "z.ISE": [0.1, 0.3, 0.2],
            "z.final_error": [0.0, 0.0, 0.0],
            "psi.final_error": [0.08, 0.0, 0.0],
        },
        **{"plant.w_max": [1e4] * 3},
    )
    text = "\n".join(edge_lines(df, spec, "z.ISE", df.iloc[0], None))
    assert "did not converge (unsettled: psi final error 0.08 (tolerance 0.05))" in text
    assert "the best converged one is variant 2" in text
    assert "did not converge" not in "\n".join(edge_lines(df, spec, "z.ISE", df.iloc[2], None))


def test_a_hold_sweep_table_carries_the_outcomes_its_summary_counts(tmp_path):
    from jaxquad.runs.sweep import run_sweep

    raw = {
        "reference": "hold",
        "T": 1.0,
        "grid": {"wind.mean.x": [0.0, 4.0, 8.0, 12.0]},
        "report": {"index": "x.ITAE", "heatmaps": ["x.ITAE"], "position_tolerance": 0.1},
    }
    out = str(tmp_path / "out")
    run_sweep(_spec(tmp_path, raw), out=out, progress=False)
    df = pd.read_parquet(os.path.join(out, "results.parquet"))
    assert {"outcome", "converged", "lost", "t_lost"} <= set(df)
    counts = df["outcome"].value_counts()
    lost = int(counts.get("lost", 0))
    assert lost >= 1 and counts.get("converged", 0) >= 1  # the data flip the sentence
    summary = open(os.path.join(out, "summary.md")).read()
    n = len(df)
    assert (
        f"not converged: {n - counts['converged']} of {n} = {(n - counts['converged']) / n:.2%}"
        f" (diverged {counts.get('diverged', 0)}, lost {lost}, unsettled "
        f"{counts.get('unsettled', 0)}; converged {counts['converged']})" in summary
    )
    assert (df["converged"] == (df["outcome"] == "converged")).all()
    lost_rows = df["outcome"] == "lost"
    assert set(df.loc[lost_rows, "lost"]) == {"x"} and df.loc[lost_rows, "t_lost"].gt(0).all()
    assert df.loc[~lost_rows, "lost"].isna().all() and df.loc[~lost_rows, "t_lost"].isna().all()
