"""The simulate plot tells the truth: after a failure the frozen state is not drawn (the
curves stop at the failure time, marked with its reason), and the title carries the
overrides."""

import numpy as np

from jaxquad.physics.state import Channels, Rotors, State
from jaxquad.reports.plotting import failure_of, failure_title, until_failure
from jaxquad.sim.result import Trajectory


def _trajectory(n=11):
    t = np.linspace(0.0, 1.0, n)
    s = State(*([t] * 12))
    ch = Channels(t, t, t, t)
    return Trajectory(t, s, ch, ch, ch, Rotors(t, t, t, t))


def test_curves_stop_at_the_failure_time():
    traj = until_failure(_trajectory(), 0.45)
    assert np.asarray(traj.t).max() == 0.4 and len(traj.s.z) == 5 and len(traj.w.w1) == 5
    assert len(until_failure(_trajectory(), None).t) == 11
    assert len(until_failure(_trajectory(), float("nan")).t) == 11


def test_the_title_says_when_and_why_it_failed():
    row = {"diverged": True, "t_diverged": 0.099, "reason": "angle bound"}
    assert failure_of(row) == (0.099, "angle bound")
    assert failure_of({"diverged": False, "t_diverged": np.nan}) is None
    title = failure_title("controller=pid", failure_of(row))
    assert title == "controller=pid\nFAILED at t = 0.099 s: angle bound (curves end there)"
    assert failure_title("x", None) == "x"


def test_the_cli_plot_of_a_failed_flight_is_drawn(tmp_path, capsys):
    from jaxquad.cli import main

    png = tmp_path / "f.png"
    args = ["simulate", "--T", "0.5", "--set", "disturbance.tx.const=2", "--plot", str(png)]
    assert main(args) == 3
    assert png.stat().st_size > 10_000


def test_heatmap_cells_without_a_sample_differ_from_cells_where_all_diverged():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from jaxquad.reports.sweep_figures import _mark_empty, _mark_failures

    fig, ax = plt.subplots()
    count = np.array([[3, 0], [2, 5]])
    fail = np.array([[1.0, 0.0], [0.5, 0.0]])
    _mark_failures(ax, fail, count)
    assert _mark_empty(ax, count) == 1
    hatches = sorted((p.get_xy(), p.get_hatch()) for p in ax.patches)
    # (1, 0): the empty bin, white and dotted; (0, 1): a partly diverged cell, hatched red
    assert hatches == [((0, 1), "//"), ((1, 0), "..")]
    crosses = [line for line in ax.lines if list(line.get_xdata()) in ([0, 1],)]
    assert len(crosses) == 2  # the all-diverged cell (0, 0) is crossed out
    plt.close(fig)
