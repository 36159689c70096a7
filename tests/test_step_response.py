"""Step-response indices (overshoot, 10-90 % rise time, 2 % settling time), accumulated in
the carry, against python-control's ``step_info`` on the recorded trajectory, and their
place in the JSON, the tables and the report options."""

import json

import numpy as np
import pytest

from jaxquad import Params, Settings, simulate
from jaxquad.physics.param_keys import with_values

control = pytest.importorskip("control")

STEP = {"ref.z": 1.0, "ref.phi": 0.2, "gains.z.c": 1.0, "gains.phi.c": 1.0}


@pytest.fixture(scope="module")
def flight():
    params = with_values(Params(), STEP)
    return simulate(
        params, Settings(reference="step", T=4.0, x64=True, record_every=1)
    )  # dt_ctrl = dt: the trajectory holds every plant step


def test_indices_match_python_control_step_info(flight):
    assert not bool(flight.diverged)
    tr = flight.trajectory
    t = np.asarray(tr.t)
    checked = 0
    for ch in ("z", "phi", "theta", "psi"):
        y = np.asarray(getattr(tr.s, ch))
        r = float(np.asarray(getattr(tr.r, ch))[0])
        got = getattr(flight.step_response, ch)
        if r == y[0]:
            assert np.isnan([float(v) for v in got]).all()
            continue
        info = control.step_info(y - y[0], T=t, yfinal=r - y[0])
        assert float(got.overshoot) == pytest.approx(info["Overshoot"], abs=1e-9)
        assert float(got.rise_time) == pytest.approx(info["RiseTime"], abs=1e-12)
        assert float(got.settling_time) == pytest.approx(info["SettlingTime"], abs=1e-12)
        checked += 1
    assert checked >= 3


def test_a_failed_flight_never_settles():
    params = with_values(Params(), {**STEP, "disturbance.tx.const": 2.0})
    r = simulate(params, Settings(reference="step", T=1.0, x64=True))
    assert bool(r.diverged) and np.isnan(float(r.step_response.phi.settling_time))


def test_the_indices_are_in_json_tables_and_report_options(capsys, tmp_path):
    from jaxquad.cli import main
    from jaxquad.spec.sweep import parse_spec

    args = ["simulate", "--json", "--reference", "step", "--T", "1", "--set", "ref.z=1"]
    assert main(args) in (0, 4)
    metrics = json.loads(capsys.readouterr().out)["metrics"]
    assert {"overshoot", "rise_time", "settling_time"} <= set(metrics["z"])
    spec = parse_spec(
        {
            "reference": "step",
            "T": 1.0,
            "grid": {"ref.z": [0.5, 1.0]},
            "report": {"index": "z.rise_time", "heatmaps": ["z.overshoot"]},
        },
        str(tmp_path / "s.toml"),
    )
    assert spec.report.index == "z.rise_time"
    with pytest.raises(Exception, match=r"\[report\] index"):
        parse_spec({"grid": {"plant.m": [0.5]}, "report": {"index": "z.rise_time"}}, "a.toml")


def test_step_terms_in_objectives_count_a_time_never_reached_as_the_horizon():
    from types import SimpleNamespace

    from jaxquad.errors import ConfigError
    from jaxquad.physics.state import Channels
    from jaxquad.references.step_response import StepIndices
    from jaxquad.spec.tune import parse_weights
    from jaxquad.tuning.objective import weighted_indices

    weights = parse_weights({"z": {"settling_time": 2.0, "overshoot": 0.5}}, "step", "t.toml")
    never = StepIndices(overshoot=10.0, rise_time=0.3, settling_time=np.nan)
    settled = StepIndices(overshoot=10.0, rise_time=0.3, settling_time=1.5)
    for indices, want in ((never, 2.0 * 4.0 + 5.0), (settled, 2.0 * 1.5 + 5.0)):
        result = SimpleNamespace(step_response=Channels(indices, indices, indices, indices),
                                 metrics=None)  # fmt: skip
        assert float(weighted_indices(result, weights, horizon=4.0)) == want
    with pytest.raises(ConfigError, match="settling_time: unknown index"):
        parse_weights({"z": {"settling_time": 1.0}}, "attitude", "t.toml")


def test_the_sweep_summary_gives_statistics_of_the_step_indices():
    from types import SimpleNamespace

    import pandas as pd

    from jaxquad.reports.sweep_results import variant_lines as _variant_lines

    cols = {
        f"{ch}.{k}": [1.0, 2.0, 3.0]
        for ch in ("z", "phi", "theta", "psi")
        for k in ("ISE", "IAE", "ITAE", "effort", "chattering")
    }
    df = pd.DataFrame(
        {**cols, "peak_rpm": 1.0, "variant": [0, 1, 2], "diverged": False, "t_diverged": np.nan}
    )
    # a stand-in spec: nothing varied, the report's tolerances (the outcome columns)
    spec = SimpleNamespace(
        varied=(),
        grid={},
        fixed={},
        base=Params(),
        report=SimpleNamespace(tolerance=0.05, position_tolerance=0.5),
    )
    df = df.assign(**{f"{ch}.final_error": 0.0 for ch in ("z", "phi", "theta", "psi")})
    plain = "\n".join(_variant_lines(df, spec, "z.ITAE"))
    assert "z.settling_time" not in plain
    df["z.overshoot"] = [5.0, 10.0, 15.0]
    df["z.settling_time"] = [0.5, np.nan, 1.5]
    text = "\n".join(_variant_lines(df, spec, "z.ITAE"))
    assert "| z.overshoot | 10 |" in text
    assert "| z.settling_time | 1 |" in text  # the mean of the two that settled
    assert "`z.settling_time`: not reached in 1 of 3 flown variants" in text
