"""The position hold ``hold`` and its gust-rejection indices (peak deviation, recovery time),
accumulated in the carry, against the same numbers computed from the recorded trajectory of
the same flights; their refusals, their place in specs, objectives and the command line."""

import json

import jax
import numpy as np
import pytest

from jaxquad import Params, Settings
from jaxquad.cli import main
from jaxquad.errors import ConfigError
from jaxquad.physics.param_keys import with_values
from jaxquad.references import gust_rejection as gr
from jaxquad.references.registry import check_reference_keys
from jaxquad.sim.batch import simulate_batch
from jaxquad.sim.features import with_features
from jaxquad.sim.inert import inert_keys
from jaxquad.spec.sweep import parse_spec

T, DT, BAND = 4.0, 1e-3, gr.RECOVERY_BAND
#: Four flights of one compiled shape: still air on the point; ref.x = 1 from 1 m away
#: (init.x = -1: the start is on the point plus the offset); a 1-cosine gust on x from
#: t = 0.5 s; a steady 2 m/s wind (under the PD outer loop flown here, a steady offset
#: beyond the band: never recovers; the integral loops: tests/test_outer_loops.py).
FLIGHTS = {
    "ref.x": [0.0, 1.0, 0.0, 0.0],
    "init.x": [0.0, -1.0, 0.0, 0.0],
    "wind.gust.x.amp": [0.0, 0.0, 5.0, 0.0],
    "wind.gust.x.start": [0.0, 0.0, 0.5, 0.0],
    "wind.gust.x.duration": [1.0, 1.0, 0.5, 1.0],
    "wind.mean.x": [0.0, 0.0, 0.0, 2.0],
}


@pytest.fixture(scope="module")
def flights():
    ov = {k: np.asarray(v) for k, v in FLIGHTS.items()}
    # dt_ctrl = dt and record_every = 1: the trajectory holds every plant step's state
    settings = Settings(reference="hold", outer="pd", T=T, x64=True, record_every=1)
    return simulate_batch(ov, settings=settings)


def _from_trajectory(result, i, t_gust):
    """Peak |p_ref - p| over t_k >= t_gust and the recovery time to BAND, in numpy from the
    recorded samples of flight i."""
    tr = jax.tree.map(lambda a: np.asarray(a)[i], result.trajectory)
    e = np.stack([tr.path.x - tr.s.x, tr.path.y - tr.s.y, tr.path.z - tr.s.z])
    dev = np.linalg.norm(e, axis=0)
    window = tr.t >= t_gust
    outside = window & (dev > BAND)
    if not outside.any():
        back = t_gust
    elif outside[-1]:
        back = np.nan
    else:
        back = tr.t[np.flatnonzero(outside)[-1] + 1]  # the first sample inside for good
    return dev[window].max(), back - t_gust


def test_hold_stays_on_its_point_moves_to_ref_x_and_keeps_its_heading(flights):
    df = flights.to_frame()
    assert not df["diverged"].any()
    still = df.iloc[0]
    assert still["converged"] and still["pos.recovery_time"] == 0.0
    assert still["pos.peak_deviation"] < 1e-4 and still["pos.t_gust"] == 0.0
    for col in ("x.final_error", "y.final_error", "z.final_error", "psi.final_error"):
        assert abs(still[col]) < 1e-4, col
    x_end = np.asarray(flights.final_state.x)
    assert x_end[1] == pytest.approx(1.0, abs=0.01) and df.iloc[1]["converged"]
    # the held heading is ref.psi (default 0.1 rad), and the flight starts on it
    assert np.asarray(flights.final_state.psi) == pytest.approx(Params().ref.psi, abs=1e-4)
    psi0 = np.asarray(flights.trajectory.s.psi)[:, 0]
    assert psi0 == pytest.approx(Params().ref.psi, abs=1e-12)


def test_peak_and_recovery_match_the_recorded_trajectory(flights):
    df = flights.to_frame()
    assert list(df["pos.t_gust"]) == [0.0, 0.0, 0.5, 0.0]
    for i in range(4):
        peak, recovery = _from_trajectory(flights, i, df["pos.t_gust"][i])
        assert df["pos.peak_deviation"][i] == pytest.approx(peak, rel=1e-12, abs=1e-15)
        if np.isnan(recovery):
            assert np.isnan(df["pos.recovery_time"][i])
        else:
            assert abs(df["pos.recovery_time"][i] - recovery) <= DT + 1e-12
    gust, offset = df.iloc[2], df.iloc[3]
    assert gust["pos.peak_deviation"] > BAND and 0.5 < gust["pos.recovery_time"] < T - 0.5
    assert df.iloc[1]["pos.peak_deviation"] == pytest.approx(1.0)  # 1 m away at t = 0
    # the steady wind holds the vehicle off the point by more than the band: not recovered
    assert offset["pos.peak_deviation"] > BAND and np.isnan(offset["pos.recovery_time"])
    one = jax.tree.map(lambda a: None if a is None else np.asarray(a)[2], flights)
    pos = one._replace(trajectory=None).to_dict()["metrics"]["pos"]
    assert pos == pytest.approx(
        {k: float(gust[f"pos.{k}"]) for k in ("peak_deviation", "recovery_time", "t_gust")}
    )


def test_the_window_and_the_meaning_of_not_recovered():
    """NaN recovery: outside the band at the last step, a failed flight, an empty window."""
    from types import SimpleNamespace

    def gusts(amps, starts):
        axis = [SimpleNamespace(amp=a, start=s) for a, s in zip(amps, starts)]
        return SimpleNamespace(gust=SimpleNamespace(x=axis[0], y=axis[1], z=axis[2]))

    assert float(gr.disturbance_start(gusts([0, 2, 1], [0.3, 1.5, 2.5]), float)) == 1.5
    assert float(gr.disturbance_start(gusts([0, 0, 0], [0.3, 1.5, 2.5]), float)) == 0.0
    acc = gr.GustAccumulator(t_from=1.0, peak2=0.25, t_out=np.nan)
    left = acc._replace(t_out=2.0)
    assert gr.finish_gust(acc, DT, 3.999, True) == pytest.approx((0.5, 0.0, 1.0))
    assert float(gr.finish_gust(left, DT, 3.999, True).recovery_time) == pytest.approx(1.001)
    for late in (
        gr.finish_gust(acc._replace(t_out=3.999), DT, 3.999, True),  # outside at the last step
        gr.finish_gust(left, DT, 3.999, False),  # failed
    ):
        assert np.isnan(float(late.recovery_time)) and float(late.peak_deviation) == 0.5
    empty = gr.finish_gust(acc._replace(peak2=np.nan), DT, 3.999, True)
    assert np.isnan(float(empty.peak_deviation)) and np.isnan(float(empty.recovery_time))


def test_ref_x_is_read_by_hold_only_and_wind_x_is_live_under_hold(capsys):
    for reference in ("helix", "attitude"):
        with pytest.raises(ConfigError, match=f"ref.x: not read by reference '{reference}'"):
            check_reference_keys(["ref.x"], Settings(reference=reference))
    check_reference_keys(["ref.x", "ref.y", "ref.z", "ref.psi"], Settings(reference="hold"))
    with pytest.raises(ConfigError, match="ref.phi: not read by reference 'hold'"):
        check_reference_keys(["ref.phi"], Settings(reference="hold"))
    with pytest.raises(ConfigError, match='settings.yaw: value "path" does not apply'):
        Settings(reference="hold", yaw="path")
    keys = ["wind.mean.x", "plant.k1"]
    windy = with_values(Params(), {"wind.mean.x": 2.0})
    # the settings the command lines below fly (the traced analysis is cached by settings)
    hold = with_features(windy, Settings(T=0.2, reference="hold", recovery_band=0.5))
    assert inert_keys(keys, [hold]) == []
    # attitude: horizontal drag reaches nothing recorded (no aerodynamics beyond drag)
    assert inert_keys(keys, [with_features(windy, Settings(T=0.2))]) == keys
    assert main(["simulate", "--T", "0.2", "--set", "wind.mean.x=2"]) == 2
    assert "wind.mean.x: does not affect any recorded output" in capsys.readouterr().err
    args = ["simulate", "--json", "--reference", "hold", "--T", "0.2", "--recovery-band", "0.5"]
    assert main([*args, "--set", "wind.mean.x=2"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["settings"]["recovery_band"] == 0.5 and out["converged"]
    assert set(out["metrics"]["pos"]) == {"peak_deviation", "recovery_time", "t_gust"}
    assert 0 < out["metrics"]["pos"]["peak_deviation"] < 0.5
    assert main([*args[:1], *args[2:], "--set", "wind.mean.x=2"]) == 0  # the table, same program
    table = capsys.readouterr().out
    assert "gust rejection from t = 0 s: peak deviation" in table and "0.5 m for good" in table
    assert main(["simulate", "--reference", "helix", "--recovery-band", "0.5"]) == 2
    assert "--recovery-band: not read by reference 'helix'" in capsys.readouterr().err


def test_specs_and_objectives_name_the_gust_indices(tmp_path):
    from types import SimpleNamespace

    from jaxquad.spec.tune import parse_weights
    from jaxquad.tuning.objective import weighted_indices

    raw = {
        "reference": "hold",
        "T": 1.0,
        "grid": {"wind.gust.x.amp": [0.0, 3.0]},
        "report": {"index": "pos.recovery_time", "heatmaps": ["pos.peak_deviation"],
                   "recovery_band": 0.2},
    }  # fmt: skip
    spec = parse_spec(raw, str(tmp_path / "s.toml"))
    assert spec.report.index == "pos.recovery_time" and spec.settings.recovery_band == 0.2
    with pytest.raises(ConfigError, match=r"\[report\] recovery_band: not read"):
        parse_spec({**raw, "reference": "helix", "report": {"recovery_band": 0.2}}, "h.toml")
    with pytest.raises(ConfigError, match=r"\[report\] index: unknown index 'pos.recovery_time'"):
        parse_spec({**raw, "reference": "helix", "report": {"index": "pos.recovery_time"}}, "h")
    with pytest.raises(ConfigError, match=r"\[report\] recovery_band: value -1"):
        parse_spec({**raw, "report": {"recovery_band": -1}}, "s.toml")
    weights = parse_weights({"pos": {"peak_deviation": 2.0, "recovery_time": 1.0}}, "hold", "t")
    never = SimpleNamespace(gust_rejection=gr.GustIndices(0.5, np.nan, 1.0))
    assert float(weighted_indices(never, weights, horizon=4.0)) == 2.0 * 0.5 + 4.0
    with pytest.raises(ConfigError, match=r"\[objective.pos\]: unknown channel"):
        parse_weights({"pos": {"peak_deviation": 1.0}}, "helix", "t")
    with pytest.raises(ConfigError, match="ISE: unknown index; allowed: peak_deviation"):
        parse_weights({"pos": {"ISE": 1.0}}, "hold", "t")


def test_a_flight_that_never_recovered_ranks_worst_after_the_diverged_ones():
    import pandas as pd

    from jaxquad.reports.sweep_stats import worst_variants

    df = pd.DataFrame(
        {
            "variant": [0, 1, 2, 3],
            "diverged": [False, False, True, False],
            "t_diverged": [np.nan, np.nan, 0.7, np.nan],
            "pos.recovery_time": [1.5, np.nan, np.nan, 0.2],
        }
    )
    assert list(worst_variants(df, "pos.recovery_time", 3)["variant"]) == [2, 1, 0]
