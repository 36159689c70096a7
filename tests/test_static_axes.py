"""Static axes are studies too: a grid over controllers alone runs (one row per controller,
nominal plant), the summary lists every value and each controller's gains with their true
origin, a fixed gain read by some rows says which, and the ECDF is drawn per controller."""

import pytest

from jaxquad.cli import main


@pytest.fixture(scope="module")
def controller_grid(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("ctl")
    spec = tmp / "ctl.toml"
    spec.write_text(
        'T = 0.3\n[grid]\n"settings.controller" = ["st-equivalent", "pid"]\n'
        '[fixed]\n"gains.z.lambda" = 40.0\n'
    )
    out = tmp / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--no-progress"]) == 0
    return out


def test_a_controller_only_grid_runs_with_one_row_per_controller(controller_grid):
    import pandas as pd

    df = pd.read_parquet(controller_grid / "results.parquet")
    assert list(df["settings.controller"]) == ["st-equivalent", "pid"]
    assert df["z.ISE"].iloc[0] != df["z.ISE"].iloc[1]


def test_the_summary_lists_every_controller_and_the_gains_origin(controller_grid):
    text = (controller_grid / "summary.md").read_text()
    assert "* controller (grid axis) `st-equivalent`, `pid`, reference" in text
    assert "controller `st-equivalent`, reference" not in text
    assert "* base gains of `st-equivalent` from Table I, with fixed `gains.z.lambda`: z: " in text
    assert "* base gains of `pid` from jaxquad's defaults (docs/controllers.md): z: " in text
    assert "kp 300" in text.split("base gains of `pid`")[1].split("\n")[0]
    assert "* `gains.z.lambda` is read by the rows of st-equivalent only" in text
