"""The realism report's outer-loop comparison (jaxquad.studies.realism_outer): the default
loop against each other one, paired over the plants, from hand-made flights whose answer is
known; its sentences flip with the data; and the configurations that fly the other loops."""

import numpy as np
import pandas as pd
import pytest

from jaxquad.reports.realism_outer import outer_lines
from jaxquad.studies.realism import OUTER_COMPARED, outer_label, split_label
from jaxquad.studies.realism_outer import outer_paired

PLANTS = 24


def _flights(label: str, offset: np.ndarray, outer: str) -> pd.DataFrame:
    """One configuration's hold flights: still air and a steady 3 m/s wind, latency 0 and 10,
    ``PLANTS`` plants; the final x error in the wind is ``offset`` (one per plant)."""
    rows = []
    for mean in (0.0, 3.0):
        for latency in (0, 10):
            for i in range(PLANTS):
                rows.append(
                    {
                        "wind.mean.x": mean,
                        "wind.turbulence.w20": 0.0,
                        "sensor.latency": latency,
                        "sample": i,
                        "x.final_error": -offset[i] if mean else 1e-4,
                        "pos.peak_deviation": 0.2 + 0.001 * i,
                        "theta.chattering": 1.0 + 0.01 * i,
                        "not_converged": False,
                    }
                )
    return pd.DataFrame(rows).assign(
        vehicle="paper", aero=False, reference="hold", controller=label, outer=outer
    )


def _study(default_offset, pd_offset):
    return pd.concat(
        [
            _flights("st-equivalent", default_offset, "pid"),
            _flights(outer_label("pd"), pd_offset, "pd"),
        ],
        ignore_index=True,
    )


def test_the_default_loop_against_pd_is_lower_where_its_offset_is_and_says_so():
    rng = np.random.default_rng(3)
    pd_offset = 0.55 + 0.05 * rng.random(PLANTS)  # the PD loop's offset, ~0.56 m
    table = outer_paired(_study(0.002 + 0.001 * rng.random(PLANTS), pd_offset))
    offset = table[table["comparison"] == "offset"].iloc[0]
    assert offset["against"] == "pd" and offset["candidate"] == "pid"
    assert offset["against value"] == pytest.approx(np.median(pd_offset))
    assert offset["verdict"] == "better" and offset["ci95 hi"] < 1
    # the same plants and the same peaks and inputs: nothing to tell apart
    for comparison in ("peak", "chattering"):
        row = table[table["comparison"] == comparison].iloc[0]
        assert row["ratio"] == 1.0 and row["verdict"] == "not distinguishable"
    text = "\n".join(outer_lines(table, "pid"))
    assert "final |x error| in a steady mean wind (each plant" in text and ") lower (" in text
    assert "peak deviation after the gust in still air (median) not distinguishable" in text


def test_equal_offsets_flip_the_sentence_to_not_distinguishable():
    rng = np.random.default_rng(4)
    same = 0.3 + 0.1 * rng.random(PLANTS)
    noisy = same * (1 + 0.05 * rng.standard_normal(PLANTS))
    table = outer_paired(_study(same, noisy))
    row = table[table["comparison"] == "offset"].iloc[0]
    assert row["ci95 lo"] <= 1 <= row["ci95 hi"] and row["verdict"] == "not distinguishable"
    assert (
        "over plants; a wind beyond the tilt limit drifts the vehicle off whatever the loop) not distinguishable"
        in "\n".join(outer_lines(table, "pid"))
    )


def test_each_compared_loop_is_a_configuration_that_writes_its_loop():
    from jaxquad.spec.sweep import parse_spec
    from jaxquad.studies.realism import configurations

    runs = {c.name: c for c in configurations(tuned_gains=None)}
    for loop in OUTER_COMPARED:
        c = runs[f"crazyflie_hold_{outer_label(loop)}"]
        spec = parse_spec(c.raw, "sweeps/realism_wind.toml")
        assert spec.settings.outer == loop and spec.settings.controller == "st-equivalent"
        assert split_label(c.controller) == ("st-equivalent", loop)
    default = parse_spec(runs["paper_helix_smc"].raw, "sweeps/realism_wind.toml")
    assert default.settings.outer == "pid" and runs["paper_helix_smc"].labels()["outer"] == "pid"
    assert default.report.position_tolerance == 0.5  # judged at 0.5 m again
