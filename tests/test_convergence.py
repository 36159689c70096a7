"""Position flights are judged on position: a flight blown off its path is lost (exit 4),
with the axis and the time it left the position tolerance for good, checked against the
recorded trajectory; the judgement on synthetic columns that flip it."""

import json

import numpy as np
import pandas as pd
import pytest

from jaxquad.cli import EXIT_NOT_CONVERGED, main
from jaxquad.sim.convergence import judge

HELIX = ["simulate", "--json", "--reference", "helix", "--T", "5"]


def test_the_windy_helix_is_lost_in_x_and_the_calm_one_converges(capsys):
    assert main([*HELIX, "--set", "wind.mean.x=15"]) == EXIT_NOT_CONVERGED == 4
    windy = json.loads(capsys.readouterr().out)
    assert windy["diverged"] is False and windy["converged"] is False
    assert windy["lost"] == "x" and 0 < windy["t_lost"] < 5
    assert abs(windy["position_error"]["x"]) > 10
    assert main(HELIX) == 0
    calm = json.loads(capsys.readouterr().out)
    assert calm["converged"] is True and calm["lost"] is None and calm["t_lost"] is None


def test_the_time_within_tolerance_matches_the_recorded_trajectory(tmp_path, capsys):
    """``within`` is accumulated in the carry; here it is recomputed from the time series
    (every control sample = every plant step) with the path the trajectory records."""
    path = tmp_path / "tr.parquet"
    args = [*HELIX[:-1], "3", "--set", "wind.mean.x=12", "--position-tolerance", "0.3"]
    assert main([*args, "--trajectory", str(path)]) == 4
    out = json.loads(capsys.readouterr().out)
    tr = pd.read_parquet(path)
    for ax in ("x", "y", "z"):
        inside = np.abs(tr[f"path.{ax}"] - tr[ax]).to_numpy() <= 0.3
        expect = float(tr["t"].to_numpy()[inside][-1]) if inside.any() else 0.0
        assert out["within"][ax] == pytest.approx(expect, abs=1.5e-3), ax
    assert out["lost"] == min(
        (ax for ax in "xyz" if abs(out["position_error"][ax]) >= 0.3),
        key=lambda ax: out["within"][ax],
    )


def _cols(ex, ey, ez, tx, ty, tz, diverged=False, angle_error=0.0):
    n = len(ex)
    cols = {"diverged": np.full(n, diverged)}
    cols |= {f"{ch}.final_error": np.full(n, angle_error) for ch in ("phi", "theta", "psi")}
    cols |= {"x.final_error": np.asarray(ex), "y.final_error": np.asarray(ey)}
    cols |= {"z.final_error": np.asarray(ez)}
    cols |= {"x.t_within": np.asarray(tx), "y.t_within": np.asarray(ty)}
    cols |= {"z.t_within": np.asarray(tz)}
    return cols


def test_the_axis_that_left_first_is_the_lost_one():
    v = judge(_cols([2.0, 0.1, 0.0], [-3.0, 0.0, 0.0], [0.0, 0.0, 0.01],
                    [4.0, 5.0, 5.0], [1.5, 5.0, 5.0], [5.0, 5.0, 5.0]))  # fmt: skip
    assert list(v["lost"]) == ["y", "", ""]
    assert v["t_lost"][0] == 1.5 and np.isnan(v["t_lost"][1:]).all()
    assert list(v["converged"]) == [False, True, True]
    # the tolerances flip it: 0.005 m on the channels makes the third flight not converged
    # (without being lost), 5 m on position makes the first one converge in position
    v = judge(_cols([2.0], [-3.0], [0.01], [4.0], [1.5], [5.0]), position_tolerance=5.0)
    assert list(v["lost"]) == [""]
    v = judge(_cols([0.0], [0.0], [0.01], [5.0], [5.0], [5.0]), tolerance=0.005)
    assert list(v["converged"]) == [False] and list(v["lost"]) == [""]


def test_a_diverged_flight_is_not_lost_and_angle_references_are_never_lost():
    v = judge(_cols([50.0], [0.0], [0.0], [0.2], [5.0], [5.0], diverged=True))
    assert list(v["lost"]) == [""] and not v["converged"][0]
    angle = {"diverged": np.array([False, False])}
    angle |= {f"{ch}.final_error": np.array([0.0, 0.2]) for ch in ("z", "phi", "theta", "psi")}
    v = judge(angle)
    assert list(v["converged"]) == [True, False] and list(v["lost"]) == ["", ""]


def test_a_tolerance_that_is_not_a_positive_number_is_refused(capsys):
    assert main(["simulate", "--T", "0.1", "--tolerance", "0"]) == 2
    assert "--tolerance" in capsys.readouterr().err
    assert main(["simulate", "--T", "0.1", "--position-tolerance", "-1"]) == 2
    assert "position_tolerance" in capsys.readouterr().err


def test_a_position_sweep_counts_lost_flights_and_ranks_by_x_indices(tmp_path):
    from jaxquad.runs.sweep import run_sweep
    from jaxquad.spec.sweep import parse_spec

    raw = {
        "reference": "helix",
        "T": 1.0,
        "grid": {"wind.mean.x": [0.0, 15.0]},
        "report": {"index": "x.ITAE", "heatmaps": ["x.ITAE"], "position_tolerance": 0.3},
    }
    spec = parse_spec(raw, str(tmp_path / "windy_helix.toml"))
    assert spec.settings.position_tolerance == 0.3
    df = run_sweep(spec, out=str(tmp_path / "out"), progress=False)
    assert {"x.ITAE", "x.final_error", "y.t_within", "tilt_limited_time"} <= set(df)
    v = judge(df, position_tolerance=0.3)
    assert list(v["lost"]) == ["", "x"]
    text = (tmp_path / "out" / "summary.md").read_text()
    assert "* lost (flew to the end, a final |p_ref - p| >= 0.3 m): 1 of 2 = 50.00% " in text
    assert "(axis that left first: x 1, y 0, z 0)" in text
    assert "tilt-limited: 1 of 2 flights" in text
    # an attitude study has no x indices to rank by
    with pytest.raises(Exception, match=r"\[report\] index"):
        parse_spec({"grid": {"plant.m": [0.5]}, "report": {"index": "x.ITAE"}}, "a.toml")


def test_a_batch_result_as_a_frame_has_one_row_per_variant_and_its_verdict():
    from jaxquad import Settings, simulate_batch

    masses = np.array([0.45, 0.5, 0.55])
    batch = simulate_batch({"plant.m": masses}, settings=Settings(T=0.3, x64=True))
    frame = batch.to_frame()
    assert len(frame) == 3
    np.testing.assert_array_equal(frame["z.ISE"], np.asarray(batch.metrics.z.ISE))
    expect = judge({k: frame[k] for k in frame.columns})["converged"]
    assert list(frame["converged"]) == list(expect) and set(frame["lost"]) == {None}
    # the varied leaf comes first, at the values flown; the outcome columns agree
    assert frame.columns[0] == "plant.m" and list(frame["plant.m"]) == list(masses)
    assert list(frame["outcome"]) == ["converged" if c else "unsettled" for c in expect]
    assert frame["t_lost"].isna().all()


def test_one_vehicle_as_a_dict_carries_its_outcome_and_a_lost_axis_with_its_time():
    from jaxquad import Params, Settings, simulate, with_values

    calm = simulate(settings=Settings(T=0.3)).to_dict()
    assert calm["outcome"] in ("converged", "unsettled") and calm["lost"] is None
    assert calm["converged"] == (calm["outcome"] == "converged") and calm["t_lost"] is None
    # (the first test's windy helix, 5 s: its compiled program)
    flight = simulate(
        with_values(Params(), {"wind.mean.x": 15.0}),
        settings=Settings(T=5.0, reference="helix"),
    )
    windy = flight.to_dict(position_tolerance=0.3)
    frame = flight._replace(trajectory=None).to_frame(position_tolerance=0.3)
    assert windy["outcome"] == "lost" and windy["lost"] == "x" and not windy["converged"]
    assert windy["t_lost"] == pytest.approx(float(frame["t_lost"].iloc[0])) and windy["t_lost"] > 0
