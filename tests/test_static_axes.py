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


def test_line_plots_and_ecdfs_draw_one_curve_per_controller(tmp_path, monkeypatch):
    import matplotlib.figure
    import numpy as np
    import pandas as pd

    from jaxquad.reports.sweep_figures import ecdf, line_plot
    from jaxquad.spec.sweep import parse_spec

    figures = []
    monkeypatch.setattr(
        matplotlib.figure.Figure, "savefig", lambda self, *a, **k: figures.append(self)
    )
    raw = {"T": 0.3, "grid": {"settings.controller": ["st-equivalent", "pid"],
                              "plant.m": [0.4, 0.6]}, "report": {"axes": ["plant.m"]}}  # fmt: skip
    spec = parse_spec(raw, str(tmp_path / "s.toml"))
    df = pd.DataFrame({
        "settings.controller": ["st-equivalent", "st-equivalent", "pid", "pid"],
        "plant.m": [0.4, 0.6, 0.4, 0.6], "z.ISE": [1.0, 2.0, 3.0, 4.0],
        "diverged": [False] * 4,
    })  # fmt: skip
    line_plot(df, spec, "z.ISE", str(tmp_path / "l.png"))
    ecdf(df, spec, ["z.ISE"], str(tmp_path / "e.png"))
    index_lines = [ln for ln in figures[0].axes[0].lines if ln.get_marker() == "o"]
    assert [ln.get_label() for ln in index_lines] == ["st-equivalent", "pid"]
    assert [list(ln.get_ydata()) for ln in index_lines] == [[1.0, 2.0], [3.0, 4.0]]
    steps = figures[1].axes[0].lines
    assert sorted(ln.get_label() for ln in steps) == ["pid", "st-equivalent"]
    assert np.all([len(ln.get_xdata()) == 2 for ln in steps])
