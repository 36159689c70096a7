"""The realism report's sentences are computed: a boundary table where turbulence moves the
boundary says so, one where it does not says latency alone sets it, and the turbulence
ratios are read from the tables."""

import numpy as np
import pandas as pd

from jaxquad.reports.realism import X, Y, boundary_lines, turbulence_lines


def _boundary(**configs):
    rows = [
        {"configuration": name, X: w, f"first {Y} not converged": b}
        for name, values in configs.items()
        for w, b in zip((0.0, 5.0, 10.0), values)
    ]
    return pd.DataFrame(rows)


def test_latency_alone_or_turbulence_moves_the_boundary_by_the_table():
    text = "\n".join(boundary_lines(_boundary(a=[20.0, 20.0, 20.0], b=[20.0, 10.0, 0.0])))
    assert "latency alone sets the boundary (turbulence does not move it) for 1 of 2" in text
    assert "a (20 samples at every intensity)" in text
    assert "turbulence moves the boundary for 1 of 2 configurations: b (20 samples in" in text
    assert "0 samples to 20 samples over the intensities" in text
    text = "\n".join(boundary_lines(_boundary(a=[20.0, 10.0, 20.0])))
    assert "latency alone" not in text and "turbulence moves the boundary for 1 of 1" in text
    text = "\n".join(boundary_lines(_boundary(a=[np.nan] * 3, b=[np.nan, np.nan, 30.0])))
    assert "no cell loses half its plants for 1 of 2: a" in text
    assert "b (none within the grid in the calmest air" in text


def _table(calm_itae, rough_itae):
    rows = []
    for w, itae in ((0.0, calm_itae), (10.0, rough_itae)):
        for latency in (0, 5):
            rows.append({X: w, Y: latency, "diverged": False, "z.ITAE": itae, "phi.ITAE": 2 * itae})
    return pd.DataFrame(rows)


def test_the_turbulence_ratio_is_the_tables():
    line = turbulence_lines({"a": _table(0.1, 0.3), "b": _table(0.2, 0.2)})[0]
    assert "at w20 = 10 over w20 = 0 m/s: a z 3x, phi 3x; b z 1x, phi 1x." in line


def _falsified(g, mc, trace):
    df = pd.DataFrame({"method": ["gradient", "montecarlo"], "J": [g, mc]})
    df.attrs["gradient_trace"] = trace
    return df


def test_the_falsify_verdict_and_the_ascent_sentence_follow_the_data():
    from jaxquad.reports.falsify import _verdict

    climbs_surrogate = [
        {"step": 0, "surrogate": float("nan"), "true": 2.0, "worst": 2.0, "nonfinite": 0},
        {"step": 1, "surrogate": 1.0, "true": 2.0, "worst": 2.0, "nonfinite": 0},
        {"step": 5, "surrogate": 3.0, "true": 1.5, "worst": 2.0, "nonfinite": 0},
    ]
    text = "\n".join(_verdict(_falsified(2.0, 2.5, climbs_surrogate)))
    assert "(**the gradient did not find a worse case**)" in text
    assert "from 1 to 3 and the worst true J from 2 to 2: it climbed the smooth law's" in text
    climbs_true = [dict(climbs_surrogate[1]), dict(climbs_surrogate[2], worst=4.0)]
    text = "\n".join(_verdict(_falsified(4.0, 2.5, climbs_true)))
    assert "**the gradient found a strictly worse case**, 1.6x" in text
    assert "climbed the smooth law's" not in text
