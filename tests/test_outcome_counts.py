"""Every summary counts diverged, lost, converged and unsettled flights separately, from one
judgement (:func:`jaxquad.sim.convergence.outcomes`): hand-made tables where each flight's end
is known, and the compare, falsify and realism writers' counts read back from their text."""

from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from jaxquad.physics.state import CHANNELS
from jaxquad.reports.compare import _outcome_table, flight_table
from jaxquad.reports.falsify import _method_lines
from jaxquad.sim.convergence import outcomes

REPORT = SimpleNamespace(tolerance=0.05, position_tolerance=0.5)


def _flights(position: bool) -> pd.DataFrame:
    """Five flights: converged, diverged, unsettled (phi 0.2 rad off), and for position
    references two lost ones (x 3 m off since t = 1 s, y 0.8 m off since t = 4 s)."""
    n = 5
    cols = {
        "diverged": [False, True, False, False, False],
        **{f"{ch}.final_error": [0.0] * n for ch in CHANNELS},
        **{f"{ch}.{ix}": [1.0] * n for ch in CHANNELS for ix in ("ITAE", "effort", "chattering")},
        **{f"{ch}.chatter_hz": [1.0] * n for ch in CHANNELS},
        "peak_rpm": [100.0] * n,
    }
    df = pd.DataFrame(cols)
    df.loc[2, "phi.final_error"] = 0.2
    if position:
        for ax in ("x", "y"):
            df[f"{ax}.final_error"] = 0.0
            df[f"{ax}.ITAE"] = 2.0
        for ax in ("x", "y", "z"):
            df[f"{ax}.t_within"] = 10.0
        df.loc[3, ["x.final_error", "x.t_within"]] = [3.0, 1.0]
        df.loc[4, ["y.final_error", "y.t_within"]] = [-0.8, 4.0]
        df["tilt_limited"] = [False, False, False, True, True]
        df["tilt_limited_time"] = [0.0, 0.0, 0.0, 5.0, 1.0]
    return df


def test_each_flight_is_counted_once_by_how_it_ended():
    att = outcomes(_flights(False), 0.05, 0.5)
    assert (att["diverged"], att["lost"], att["converged"], att["unsettled"]) == (1, 0, 3, 1)
    assert not att["position"] and "tilt_limited" not in att
    pos = outcomes(_flights(True), 0.05, 0.5, T=10.0)
    assert (pos["diverged"], pos["lost"], pos["converged"], pos["unsettled"]) == (1, 2, 1, 1)
    assert pos["lost_axis"] == {"x": 1, "y": 1, "z": 0}
    assert pos["tilt_limited"] == 2 and pos["tilt_limited_time_share"] == pytest.approx(0.12)
    # a looser position tolerance turns the y flight (0.8 m off) from lost to converged
    loose = outcomes(_flights(True), 0.05, 1.0)
    assert (loose["lost"], loose["converged"]) == (1, 2)


def _compare_table(position: bool) -> pd.DataFrame:
    df = _flights(position)
    return df.assign(
        flight="pid-tuned", controller="pid", gains="tuned", **{"settings.dt_ctrl": 1e-3}
    )


def test_the_comparison_counts_lost_converged_and_unsettled_per_flight():
    t = flight_table(_compare_table(True), 0.05, 0.5, T=10.0)
    row = t.iloc[0]
    assert (row.failure_rate, row.lost, row.converged, row.unsettled) == (0.2, 0.4, 0.2, 0.2)
    assert row.tilt_limited == 0.4 and row.tilt_limited_time == pytest.approx(0.12)
    assert row["x.ITAE.median"] == 2.0
    text = "\n".join(_outcome_table(t))
    assert "| diverged | 95 % interval | lost | converged | unsettled | tilt-limited" in text
    assert (
        "| pid-tuned | 1 | 20.00% | [" in text and "| 40.00% | 20.00% | 20.00% | 40.00% |" in text
    )
    att = flight_table(_compare_table(False), 0.05, 0.5)
    text = "\n".join(_outcome_table(att))
    assert "lost" not in text and "tilt" not in text
    assert "| 60.00% | 20.00% |" in text  # converged 3 of 5, unsettled 1 of 5


def test_falsify_counts_how_each_methods_kept_variants_ended():
    df = _flights(True).assign(method=["gradient"] * 3 + ["montecarlo"] * 2, rollouts=8)
    df["J"] = np.arange(5.0)
    text = "\n".join(_method_lines(df, REPORT, 10.0))
    assert (
        "| method | rollouts | worst J | kept | diverged | lost | converged | unsettled |" in text
    )
    assert "| gradient | 8 | 2 | 3 | 1 | 0 | 1 | 1 |" in text
    assert "| montecarlo | 8 | 4 | 2 | 0 | 2 | 0 | 0 |" in text
    assert "lost = flew to the end off the path" in text
    strict = SimpleNamespace(tolerance=0.05, position_tolerance=0.1)
    att = _flights(False).assign(method="cmaes", rollouts=8, J=1.0)
    text = "\n".join(_method_lines(att, strict, 10.0))
    assert "| cmaes | 8 | 1 | 5 | 1 | 3 | 1 |" in text and "lost" not in text
