"""What the plants do not pin down, on studies whose answer is known: with only z scored, no
plant can feel psi's alpha (flat; psi's lambda only through the rotors, at its box's top);
a tuned point placed on the box's lower edge is named
at the edge; an interior gain the objective depends on is named neither. The scans (one
batched evaluation) are checked against the same points flown apart, in another order."""

import math

import numpy as np
import pytest
from tiny_tuning import tiny_tune_raw

from jaxquad.reports.tuning_sensitivity import sensitivity_figure, sensitivity_lines
from jaxquad.spec.tune import parse_tune_spec
from jaxquad.tuning import sensitivity
from jaxquad.tuning.objective import draw_plants, evaluate, initial_log_gains


def _spec():
    raw = tiny_tune_raw()
    raw["tune"]["channels"] = ["z", "psi"]
    raw["objective"] = {"z": {"ITAE": 1.0, "ISE": 1.0}}  # psi is not scored
    return parse_tune_spec(raw)


def test_edges_and_flatness_on_hand_made_numbers():
    lo, hi = np.array([1.0, 1.0, 1.0, 1.0]), np.array([100.0, 100.0, 100.0, 100.0])
    width = math.log(100.0)  # 2 % of it: a factor exp(0.0921) = 1.0965
    tuned = [1.0, math.exp(0.019 * width), math.exp(0.021 * width), 100.0 * 1.5]
    assert sensitivity.at_edge(tuned, lo, hi).tolist() == [True, True, False, True]  # 150: out
    assert sensitivity.at_edge([100 / math.exp(0.019 * width)], lo[:1], hi[:1]).tolist() == [True]
    assert not sensitivity.at_edge([10.0], lo[:1], hi[:1])[0]  # the centre
    objective = [[2.0, 2.0, 2.0], [1.99, 2.0, 2.019], [2.0, 2.03, 2.0], [2.0, math.inf, 2.0]]
    change = sensitivity.changes(objective, 2.0)
    np.testing.assert_allclose(change[:3], [0.0, 0.0095, 0.015], rtol=1e-12)
    assert math.isinf(change[3])  # a point that failed is felt, never flat
    assert sensitivity.flat(change).tolist() == [True, True, False, False]


@pytest.fixture(scope="module")
def scans():
    spec = _spec()
    plants = draw_plants(spec, 3, 21)
    g0 = np.exp(initial_log_gains(spec))
    lo, hi = sensitivity.box(spec)
    interior = sensitivity.scan(spec, g0, plants)
    at_edge = g0.copy()
    at_edge[0] = lo[0]  # gains.z.lambda on its lower edge
    edged = sensitivity.scan(spec, at_edge, plants)
    return spec, plants, g0, interior, edged


def test_a_gain_no_plant_feels_is_flat_and_an_interior_sensitive_one_is_neither(scans):
    spec, plants, g0, interior, _ = scans
    assert interior.keys == [
        "gains.z.lambda",
        "gains.z.alpha",
        "gains.psi.lambda",
        "gains.psi.alpha",
    ]
    assert {"gains.psi.lambda", "gains.psi.alpha"} <= set(interior.flat)
    assert interior.change[3] < 1e-9  # psi's alpha is not felt (to rounding)
    assert interior.change[2] < sensitivity.FLAT  # psi's lambda: only through the rotors
    assert "gains.z.lambda" not in interior.flat and interior.change[0] > 0.05
    assert interior.edge == []  # the initial gains: the box's centre
    # the batch's layout, against the same points flown apart in another order (p major,
    # the tuned point last), as many rows as the scan's (its compiled shape)
    lo, hi = sensitivity.box(spec)
    P, G = sensitivity.POINTS, len(g0)
    rows = []
    for p in range(P):
        for i in range(G):
            g = g0.copy()
            g[i] = interior.grid[i][p]  # the grid's own values: the law chatters, and
            # a gain 1 ulp off may move J by 1e-4
            rows.append(g)
    values = evaluate(spec, np.array([*rows, g0]), plants)
    want = values[:-1].reshape(P, G).T
    np.testing.assert_allclose(interior.objective, want, rtol=1e-12)
    assert interior.tuned_objective == pytest.approx(values[-1], rel=1e-12)
    # log-spaced from edge to edge
    spaced = lo[:, None] * (hi / lo)[:, None] ** (np.arange(P) / (P - 1))
    np.testing.assert_allclose(interior.grid, spaced, rtol=1e-12)


def test_a_tuned_point_on_the_box_edge_is_named_at_the_edge(scans, tmp_path):
    spec, _, _, interior, edged = scans
    assert edged.edge == ["gains.z.lambda"]
    lines = "\n".join(sensitivity_lines(edged.as_dict(), spec.options.random_search_box))
    assert "* gains.z.lambda (2, lower edge 2): at the box's edge" in lines
    assert "the optimum may lie outside: widen `box`" in lines
    assert "gains.psi.alpha (0.00%)" in lines.split("flat: these plants do not determine it")[0]
    assert "gains.z.lambda (" not in lines.split("widen")[1]  # at the edge, not flat
    plain = "\n".join(sensitivity_lines(interior.as_dict(), 30.0))
    assert "No tuned gain is within 2% of its box's edge" in plain
    path = tmp_path / "sensitivity.png"
    sensitivity_figure(edged.as_dict(), str(path), "tiny")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
