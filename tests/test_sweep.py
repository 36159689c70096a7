"""Sweeps: spec validation, variant tables, chunked execution, resume, sharding, hosts."""

import json
import os
import signal
import socket
import subprocess
import sys
import textwrap
import time

import numpy as np
import pandas as pd
import pytest
from scipy.stats import beta

from jaxquad.errors import ConfigError
from jaxquad.reports.sweep_stats import wilson_interval
from jaxquad.runs.sweep import run_sweep
from jaxquad.spec.sampling import variant_table
from jaxquad.spec.sweep import load_spec, parse_spec

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

SMALL = """
T = 0.3
dt = 1e-3
chunk = 5
seed = 3
[grid]
"gains.phi.lambda" = [5.0, 15.0, 40.0]
[montecarlo]
samples = 4
[montecarlo.fields]
"plant.m" = { dist = "uniform", low = 0.7, high = 1.3, relative = true }
"plant.k4" = { dist = "lognormal", median = 5.56e-4, sigma = 0.3 }
"""


def _write(tmp_path, text, name="spec.toml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return str(path)


def _parts(out) -> list[str]:
    return sorted(p for p in os.listdir(os.path.join(out, "parts")) if p.endswith(".parquet"))


def _same(a: pd.DataFrame, b: pd.DataFrame):
    pd.testing.assert_frame_equal(
        a.reset_index(drop=True), b.reset_index(drop=True), check_exact=True
    )


@pytest.mark.parametrize(
    "text,message",
    [
        ('T = 1.0\nsteps = 3\n[grid]\n"plant.m" = [0.5]', "spec.toml: steps: unknown key"),
        ('[grid]\n"plant.mass" = [0.5]', "spec.toml: [grid] plant.mass: unknown key 'mass'"),
        (
            '[grid]\n"plant.m" = { linspace = [0.4, 0.6, 0] }',
            "spec.toml: [grid] plant.m: empty range",
        ),
        ('[grid]\n"plant.m" = []', "spec.toml: [grid] plant.m: empty range"),
        (
            '[grid]\n"plant.m" = [0.5, -0.1]',
            "spec.toml: [grid] plant.m: value -0.1 (variant 1) is out of range",
        ),
        (
            '[montecarlo]\nsamples = 4\n[montecarlo.fields]\n"plant.m" = { dist = "normal", mean = 0.5, std = 0.1 }',
            "spec.toml: [montecarlo.fields] plant.m: normal can produce values in [-inf, inf], outside the allowed range (> 0)",
        ),
        (
            '[montecarlo]\nsamples = 4\n[montecarlo.fields]\n"plant.m" = { dist = "uniform", low = 1.3, high = 0.7, relative = true }',
            "spec.toml: [montecarlo.fields] plant.m: empty range",
        ),
        (
            '[montecarlo]\nsamples = 4\n[montecarlo.fields]\n"plant.k1" = { dist = "uniform", low = -0.5, high = 1.0 }',
            "spec.toml: [montecarlo.fields] plant.k1: uniform can produce values in [-0.5, 1]",
        ),
        ('law = "lqr"\n[grid]\n"plant.m" = [0.5]', "spec.toml: law: unknown value 'lqr'"),
        ('controller = "lqr"\n[grid]\n"plant.m" = [0.5]', "spec.toml: controller: unknown value"),
        (
            'controller = "smc"\nlaw = "paper"\n[grid]\n"plant.m" = [0.5]',
            "spec.toml: law: give controller or law",
        ),
        (
            'controller = "smc"\n[grid]\n"gains.z.lambda" = [1.0]',
            "spec.toml: [grid] gains.z.lambda: the controller 'smc' has no gain 'lambda'",
        ),
        (
            '[fixed]\n"gains.z.alpha" = -1\n[grid]\n"plant.m" = [0.5]',
            "spec.toml: [fixed] gains.z.alpha: value -1.0 is out of range",
        ),
        ("T = 1.0", "spec.toml: [grid]: nothing varies"),
        (
            'stability_box = { tilt = 0.3 }\n[grid]\n"plant.m" = [0.5]',
            "spec.toml: stability_box tilt: unknown key",
        ),
    ],
)
def test_bad_specs_are_refused_naming_the_key(tmp_path, text, message):
    with pytest.raises(ConfigError) as err:
        load_spec(_write(tmp_path, text))
    assert str(err.value).startswith(message), str(err.value)


def test_variant_table_grid_times_monte_carlo(tmp_path):
    spec = load_spec(_write(tmp_path, SMALL))
    table = variant_table(spec)
    assert len(table) == spec.n_variants == 12
    assert list(table["variant"]) == list(range(12))
    # every cell flies the same 4 plants (common random numbers)
    for _, g in table.groupby("cell"):
        np.testing.assert_array_equal(g["plant.m"].to_numpy(), table["plant.m"].to_numpy()[:4])
    assert table["plant.m"].between(0.35, 0.65).all()
    assert sorted(table["gains.phi.lam"].unique()) == [5.0, 15.0, 40.0]


@pytest.mark.parametrize("sampler", ["random", "sobol", "lhs"])
def test_samplers_cover_the_range(sampler):
    spec = parse_spec(
        {
            "montecarlo": {
                "samples": 256,
                "sampler": sampler,
                "fields": {"plant.m": {"dist": "uniform", "low": 0.4, "high": 0.6}},
            }
        }
    )
    m = variant_table(spec)["plant.m"].to_numpy()
    assert m.min() >= 0.4 and m.max() <= 0.6
    # a stratified sampler puts exactly 1/8 of the points in each eighth
    counts = np.histogram(m, bins=8, range=(0.4, 0.6))[0]
    if sampler != "random":
        assert (counts == 32).all(), counts
    assert abs(m.mean() - 0.5) < 0.01


def test_truncnormal_and_relative_lognormal_stay_in_support():
    spec = parse_spec(
        {
            "montecarlo": {
                "samples": 500,
                "fields": {
                    "plant.k1": {
                        "dist": "truncnormal",
                        "mean": 1.0,
                        "std": 0.5,
                        "low": 0.5,
                        "high": 1.2,
                        "relative": True,
                    },
                    "plant.Ixx": {
                        "dist": "lognormal",
                        "median": 1.0,
                        "sigma": 0.2,
                        "relative": True,
                    },
                },
            }
        }
    )
    t = variant_table(spec)
    assert t["plant.k1"].between(0.5 * 0.3729, 1.2 * 0.3729).all()
    assert (t["plant.Ixx"] > 0).all() and abs(np.median(t["plant.Ixx"]) / 0.005 - 1) < 0.05


def test_chunked_sweep_has_one_row_per_variant_and_is_reproducible(tmp_path):
    spec = load_spec(_write(tmp_path, SMALL))
    a = run_sweep(spec, out=str(tmp_path / "a"), devices=1, progress=False)
    assert len(a) == 12 and list(a["variant"]) == list(range(12))
    assert {
        "plant.m",
        "gains.phi.lambda",
        "z.ISE",
        "phi.IAE",
        "peak_rpm",
        "diverged",
        "t_diverged",
        "variant",
        "seed",
    } <= set(a.columns)
    assert len(_parts(tmp_path / "a")) == 3  # 12 variants, chunk 5
    b = run_sweep(spec, out=str(tmp_path / "b"), devices=1, progress=False, report=False)
    _same(a, b)
    _same(a, pd.read_parquet(tmp_path / "a" / "results.parquet"))
    assert (tmp_path / "a" / "summary.md").exists() and (
        tmp_path / "a" / "heatmap_z_ISE.png"
    ).exists()


def test_sharded_over_4_devices_equals_unsharded(tmp_path):
    import jax

    assert len(jax.devices()) == 4
    spec = load_spec(_write(tmp_path, SMALL.replace("chunk = 5", "chunk = 8")))
    one = run_sweep(spec, out=str(tmp_path / "one"), devices=1, progress=False, report=False)
    four = run_sweep(spec, out=str(tmp_path / "four"), devices=4, progress=False, report=False)
    _same(one, four)


def test_resume_is_refused_for_another_spec_and_out_is_protected(tmp_path):
    spec = load_spec(_write(tmp_path, SMALL))
    out = str(tmp_path / "o")
    run_sweep(spec, out=out, devices=1, progress=False, report=False)
    other = load_spec(_write(tmp_path, SMALL.replace("seed = 3", "seed = 4"), "other.toml"))
    with pytest.raises(ConfigError, match="holds a run of a different spec"):
        run_sweep(other, out=out, resume=True, devices=1, progress=False)
    with pytest.raises(ConfigError, match="holds results of another spec"):
        run_sweep(other, out=out, devices=1, progress=False)
    run_sweep(other, out=out, force=True, devices=1, progress=False, report=False)
    assert json.load(open(os.path.join(out, "manifest.json")))["spec"] == "other"


def test_resume_after_stopping_equals_an_uninterrupted_run(tmp_path):
    spec = load_spec(_write(tmp_path, SMALL))
    out = str(tmp_path / "r")
    assert run_sweep(spec, out=out, devices=1, progress=False, stop_after=1) is None
    assert len(_parts(out)) == 1
    resumed = run_sweep(spec, out=out, resume=True, devices=1, progress=False, report=False)
    full = run_sweep(spec, out=str(tmp_path / "full"), devices=1, progress=False, report=False)
    _same(resumed, full)


def _cli(*args, **kw):
    env = dict(os.environ, PYTHONPATH=ROOT, XLA_FLAGS="")
    return subprocess.Popen(
        [sys.executable, "-m", "jaxquad.cli", "sweep", *args, "--no-progress"],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kw,
    )


def test_sigkill_mid_sweep_then_resume_equals_uninterrupted(tmp_path):
    spec = _write(
        tmp_path,
        """
        T = 10.0
        dt = 1e-3
        chunk = 4
        [grid]
        "gains.z.lambda" = { linspace = [20.0, 80.0, 10] }
        "gains.z.alpha" = [1.0, 4.0, 9.0, 16.0]
        """,
    )
    out = str(tmp_path / "killed")
    proc = _cli(spec, "--out", out)
    parts = os.path.join(out, "parts")
    deadline = time.time() + 120
    while time.time() < deadline and not (
        os.path.isdir(parts) and any(p.endswith(".parquet") for p in os.listdir(parts))
    ):
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = [p for p in os.listdir(parts) if p.endswith(".parquet")]
    assert 1 <= len(done) < 10, done  # killed in the middle
    # the resume and the uninterrupted run in this process, on one device as the killed
    # one ran: one compiled program for both (a process start and a compilation fewer)
    resumed = run_sweep(load_spec(spec), out=out, resume=True, devices=1, progress=False)
    full = run_sweep(
        load_spec(spec), out=str(tmp_path / "full"), devices=1, progress=False, report=False
    )
    _same(resumed, full)
    _same(pd.read_parquet(os.path.join(out, "results.parquet")), full)


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_two_processes_on_localhost_produce_the_same_table_as_one(tmp_path):
    spec = _write(tmp_path, SMALL)
    # one process: this one, whose earlier tests compiled SMALL's program
    one = run_sweep(
        load_spec(spec), out=str(tmp_path / "one"), devices=1, progress=False, report=False
    )
    two = str(tmp_path / "two")
    coord = f"127.0.0.1:{_free_port()}"
    procs = [
        _cli(
            spec,
            "--out",
            two,
            "--coordinator",
            coord,
            "--num-processes",
            "2",
            "--process-id",
            str(i),
        )
        for i in range(2)
    ]
    codes = [p.wait(timeout=300) for p in procs]
    assert codes == [0, 0], [p.stderr.read() for p in procs]
    _same(one, pd.read_parquet(os.path.join(two, "results.parquet")))


def test_wilson_interval_closed_form():
    lo, hi = wilson_interval(0, 100)
    assert lo == 0.0 and abs(hi - 3.84 / 103.84) < 1e-3  # z^2/(n+z^2)
    lo, hi = wilson_interval(50, 100)
    assert abs((lo + hi) / 2 - 0.5) < 1e-12 and abs(hi - 0.5970) < 1e-3


def test_controller_sample_time_axis_compiles_per_value_and_matches_single_runs(tmp_path):
    # (T = 0.3 s: at 1 ms the batch and the single run are the programs ONE_FIELD's sweep
    # and its replay's simulate line compile)
    from jaxquad.physics.param_keys import with_values
    from jaxquad.physics.params import Params
    from jaxquad.sim.batch import simulate
    from jaxquad.sim.settings import Settings

    spec = load_spec(
        _write(
            tmp_path,
            """
        T = 0.3
        dt = 1e-3
        chunk = 4
        [grid]
        "plant.m" = [0.45, 0.55]
        "settings.dt_ctrl" = [1e-3, 2e-3]
        """,
        )
    )
    df = run_sweep(spec, out=str(tmp_path / "dtc"), devices=1, progress=False, report=False)
    assert list(df["variant"]) == [0, 1, 2, 3]
    for _, row in df.iterrows():
        single = simulate(
            with_values(Params(), {"plant.m": row["plant.m"]}),
            Settings(T=0.3, dt=1e-3, dt_ctrl=row["settings.dt_ctrl"]),
        )
        assert float(single.metrics.z.ISE) == pytest.approx(row["z.ISE"], rel=1e-5)
    assert df.loc[0, "z.ISE"] != df.loc[1, "z.ISE"]  # same mass, other sample time
    with pytest.raises(ConfigError, match="not a whole multiple"):
        load_spec(_write(tmp_path, '[grid]\n"settings.dt_ctrl" = [1.5e-3]', "bad.toml"))


def test_sobol_indices_find_the_only_parameter_that_matters(tmp_path):
    # Hover at 1 m, level: rotational drag k4 never acts (dphi = 0), the mass does.
    spec = load_spec(
        _write(
            tmp_path,
            """
        reference = "hover"
        law = "equivalent"
        T = 1.0
        dt = 1e-3
        chunk = 256
        [montecarlo]
        samples = 64
        sampler = "sobol"
        sensitivity = true
        [montecarlo.fields]
        "plant.m" = { dist = "uniform", low = 0.7, high = 1.3, relative = true }
        "plant.k4" = { dist = "uniform", low = 0.5, high = 2.0, relative = true }
        [report]
        index = "z.ISE"
        axes = ["plant.m", "plant.k4"]
        """,
        )
    )
    out = str(tmp_path / "sob")
    df = run_sweep(spec, out=out, devices=1, progress=False)
    assert len(df) == 64 * 4
    from jaxquad.reports.sweep_stats import sobol_table

    sob = sobol_table(df, spec, ["z.ISE"]).set_index("field")
    assert sob.loc["plant.m", "total"] > 0.9
    assert (
        abs(sob.loc["plant.k4", "total"]) < 1e-6 and abs(sob.loc["plant.k4", "first_order"]) < 1e-6
    )
    assert "Sobol" in open(os.path.join(out, "summary.md")).read()
    from jaxquad.reports.sweep_stats import first_order_given_data

    given = first_order_given_data(df, spec, ["z.ISE"]).set_index("field")
    assert given.loc["plant.m", "first_order"] > 0.8
    assert given.loc["plant.k4", "first_order"] < 0.2  # bias ~ bins / n = 20 / 256


def test_stability_columns_in_a_sweep_table(tmp_path):
    spec = load_spec(
        _write(
            tmp_path,
            """
        T = 0.5
        dt = 1e-3
        stability = true
        stability_box = { angle = 0.25, rate = 1.0, dz = 2.0, Wr = 50.0 }
        chunk = 4
        [grid]
        "plant.m" = [0.5, 0.6]
        "gains.phi.alpha" = [5.0, 50.0]
        """,
        )
    )
    df = run_sweep(spec, out=str(tmp_path / "st"), devices=1, progress=False, report=False)
    for ch in ("z", "phi", "theta", "psi"):
        for col in ("cond_holds", "C", "K_m", "K_M", "q", "U_M", "lambda_margin", "alpha_margin"):
            assert f"{ch}.{col}" in df.columns  # a posteriori
            assert f"{ch}.apriori.{col}" in df.columns  # a priori (jaxquad.stability.a_priori)
    nominal = df[df["plant.m"] == 0.5]
    assert (nominal["z.C"] < 1e-4).all()  # exact model: h_eff = 0 (float32)
    assert (df.loc[df["plant.m"] == 0.6, "z.K_m"] - 0.5 / 0.6).abs().max() < 1e-5
    # alpha enters the margin linearly: K_m alpha / C
    a = df[(df["plant.m"] == 0.6)].set_index("gains.phi.alpha")["phi.alpha_margin"]
    assert a.loc[50.0] / a.loc[5.0] == pytest.approx(10.0, rel=1e-5)


ONE_AXIS = """
T = 0.3
chunk = 5
[grid]
"gains.phi.lambda" = [5.0, 15.0, 40.0]
[report]
heatmaps = []
"""
ONE_FIELD = """
T = 0.3
chunk = 5
[montecarlo]
samples = 5
[montecarlo.fields]
"plant.m" = { dist = "uniform", low = 0.7, high = 1.3, relative = true }
"""
THREE_AXES = """
T = 0.3
chunk = 5
[grid]
"gains.phi.lambda" = [5.0, 15.0]
"gains.phi.alpha" = [1.0, 5.0]
"plant.m" = [0.5, 0.6]
"""


@pytest.mark.parametrize("text", [ONE_AXIS, ONE_FIELD], ids=["one-grid-axis", "one-mc-field"])
def test_a_study_that_varies_one_key_gets_line_plots_not_a_crash(tmp_path, text):
    out = str(tmp_path / "out")
    df = run_sweep(load_spec(_write(tmp_path, text)), out=out, devices=1, progress=False)
    assert len(df) in (3, 5)
    files = set(os.listdir(out))
    assert {"line_z_ISE.png", "failure_map.png", "summary.md"} <= files
    assert not any(f.startswith("heatmap_") for f in files)
    summary = open(os.path.join(out, "summary.md")).read()
    assert "Figures over `" in summary and "pools" not in summary
    n, k = len(df), int((~df["converged"]).sum())
    assert int(df["diverged"].sum()) == 0
    if text is ONE_AXIS:
        # a grid is chosen values, not draws: counts, and why no certificate
        assert "no interval and no certificate" in summary
        assert "with 99 % confidence" not in summary
    else:
        # k of n Monte Carlo draws not converged: the exact one-sided Clopper-Pearson bound
        # beta.ppf(0.99, k + 1, n - k)
        # (1 - 0.01^(1/n) at k = 0; 1 at k = n)
        bound = 1.0 if k == n else beta.ppf(0.99, k + 1, n - k)
        if k == 0:
            bound = 1 - 0.01 ** (1 / n)
        assert f"with 99 % confidence, P(not converged) <= {bound:.3g}" in summary
        assert "no interval and no certificate" not in summary


def test_a_heatmap_over_two_of_three_axes_says_what_it_pools(tmp_path):
    out = str(tmp_path / "out")
    run_sweep(load_spec(_write(tmp_path, THREE_AXES)), out=out, devices=1, progress=False)
    summary = open(os.path.join(out, "summary.md")).read()
    assert (
        "Figures over `gains.phi.lambda`, `gains.phi.alpha`; each cell pools the variants of "
        "every value of `plant.m`." in summary
    )


def test_sensitivity_with_a_single_field_is_refused_before_the_run(tmp_path):
    text = ONE_FIELD.replace("samples = 5", "samples = 8\nsensitivity = true")
    with pytest.raises(ConfigError, match="sensitivity: needs at least two"):
        load_spec(_write(tmp_path, text))


def test_a_study_too_large_for_this_machine_is_refused_before_anything_runs(tmp_path):
    text = """
    [grid]
    "gains.z.lambda" = { linspace = [1.0, 100.0, 100000] }
    "gains.z.alpha" = { linspace = [1.0, 100.0, 100000] }
    """
    spec = load_spec(_write(tmp_path, text))
    out = tmp_path / "out"
    with pytest.raises(ConfigError, match=r"study: 10_000_000_000 variants need ~.* GiB"):
        run_sweep(spec, out=str(out), devices=1, progress=False)
    assert not out.exists()


def test_recorded_trajectories_that_cannot_fit_are_refused_before_compiling():
    from jaxquad import Settings, simulate_batch

    settings = Settings(T=100.0, record_every=1)
    with pytest.raises(ConfigError, match="settings.record_every: value 1 keeps 100_000 samples"):
        simulate_batch({"plant.m": np.full(1000, 0.5)}, settings=settings)


def test_the_summary_maps_condition_3_4_against_the_outcome(tmp_path):
    text = """
    T = 0.3
    chunk = 5
    stability = true
    [grid]
    "gains.phi.lambda" = [0.5, 15.0, 40.0]
    "gains.phi.alpha" = [0.1, 5.0]
    [report]
    heatmaps = ["phi.ISE", "phi.cond_holds"]
    """
    out = str(tmp_path / "out")
    df = run_sweep(load_spec(_write(tmp_path, text)), out=out, devices=1, progress=False)
    summary = open(os.path.join(out, "summary.md")).read()
    assert "## Condition (3.4) against the outcome" in summary
    holds = df["phi.cond_holds"].astype(bool)
    assert (
        f"| phi | {df['phi.apriori.cond_holds'].astype(bool).mean():.1%} | {holds.mean():.1%} |"
        in summary
    )
    assert os.path.exists(os.path.join(out, "heatmap_phi_cond_holds.png"))
    # provenance: versions, resolved settings and base gains in the summary and the table
    assert "* base gains of `st-equivalent` from Table I: z: lambda 60, alpha 1" in summary
    meta = json.loads(pd.read_parquet(os.path.join(out, "results.parquet")).attrs["jaxquad"])
    assert meta["settings"]["T"] == 0.3 and meta["settings"]["stability"] is True
    assert meta["gains"]["gains.theta.lambda"] == 15.0 and meta["jax"] != "unknown"
    with pytest.raises(ConfigError, match="unknown index 'phi.cond_holds'"):
        load_spec(_write(tmp_path, text.replace("stability = true", ""), "no_stab.toml"))


def test_csv_beside_parquet_holds_the_same_table_and_is_in_the_manifest(tmp_path):
    out = str(tmp_path / "out")
    df = run_sweep(
        load_spec(_write(tmp_path, ONE_AXIS)), out=out, devices=1, progress=False, csv=True
    )
    csv = pd.read_csv(os.path.join(out, "results.csv"))
    # float32 columns round-trip exactly through their shortest decimal form
    assert (csv["z.ISE"].to_numpy().astype(df["z.ISE"].dtype) == df["z.ISE"].to_numpy()).all()
    assert list(csv["variant"]) == list(df["variant"])
    with open(os.path.join(out, "manifest.json")) as fh:
        assert "results.csv" in json.load(fh)["files"]


def test_replays_reproduce_the_table_and_their_command_lines_rerun_the_variant(tmp_path, capsys):
    import shlex

    from jaxquad.cli import main
    from jaxquad.reports.replay import command_line, picked_variants, replay
    from jaxquad.reports.sweep_stats import converged

    text = ONE_FIELD.replace("samples = 5", "samples = 4") + "[report]\nreplay = 1\n"
    spec = load_spec(_write(tmp_path, text))
    out = str(tmp_path / "out")
    df = run_sweep(spec, out=out, devices=1, progress=False)
    assert {"replay_best_1.png", "replay_worst_1.png"} <= set(os.listdir(out))
    best = picked_variants(df, "z.ISE", 1)["best"].iloc[0]
    assert best["z.ISE"] == df.loc[~df["diverged"].astype(bool), "z.ISE"].min()
    again = replay(spec, best)
    np.testing.assert_allclose(float(again.metrics.z.ISE[0]), best["z.ISE"], rtol=1e-6)
    line = command_line(spec, best)
    assert line in open(os.path.join(out, "summary.md")).read()
    capsys.readouterr()
    # the replay's exit status is the table's verdict: 0 converged, 4 flew to the end but not
    converged_in_table = bool(
        converged(df, spec.report.tolerance)[df["variant"] == best["variant"]].iloc[0]
    )
    assert main([*shlex.split(line)[1:], "--json"]) == (0 if converged_in_table else 4)
    got = json.loads(capsys.readouterr().out)["metrics"]["z"]["ISE"]
    np.testing.assert_allclose(got, best["z.ISE"], rtol=1e-5)


# ----------------------------------------------------------------------------- report phase
#: (SMALL itself: the report phase's tests fly the program the first tests compiled)
REPORTED = SMALL


def _interrupt_after(monkeypatch, stage: str):
    """Make the report phase raise KeyboardInterrupt (as SIGTERM does in the CLI): right
    after results.parquet is renamed into place, or after the figures are drawn."""
    import jaxquad.reports.sweep as report

    real = report.write_report

    def interrupted(spec, df, out, **kw):
        if stage == "drawn":
            real(spec, df, out, **kw)
        raise KeyboardInterrupt

    monkeypatch.setattr(report, "write_report", interrupted)

    def restore():
        monkeypatch.setattr(report, "write_report", real)

    return restore


@pytest.mark.parametrize("stage", ["merged", "drawn"])
def test_a_sweep_interrupted_in_its_report_phase_resumes_or_starts_over(
    tmp_path, monkeypatch, stage
):
    spec = load_spec(_write(tmp_path, REPORTED))
    full = run_sweep(spec, out=str(tmp_path / "full"), devices=1, progress=False)
    for flag in ("resume", "force"):
        out = str(tmp_path / flag)
        restore = _interrupt_after(monkeypatch, stage)
        with pytest.raises(KeyboardInterrupt):
            run_sweep(spec, out=out, devices=1, progress=False)
        restore()
        assert os.path.exists(os.path.join(out, "results.parquet"))
        assert not os.path.exists(os.path.join(out, "summary.md"))
        assert [n for n in os.listdir(out) if "staging" in n or ".tmp-" in n] == []
        df = run_sweep(spec, out=out, devices=1, progress=False, **{flag: True})
        _same(df, full)
        _same(pd.read_parquet(os.path.join(out, "results.parquet")), full)
        names = sorted(n for n in os.listdir(out) if n.endswith((".md", ".png")))
        assert names == sorted(
            n for n in os.listdir(tmp_path / "full") if n.endswith((".md", ".png"))
        )
        with open(os.path.join(out, "manifest.json")) as fh:
            manifest = json.load(fh)
        assert "pending" not in manifest and set(names) <= set(manifest["files"])


def test_an_unreadable_manifest_is_moved_aside_under_force_never_deleted(tmp_path, capsys):
    spec = load_spec(_write(tmp_path, REPORTED))
    out = str(tmp_path / "o")
    full = run_sweep(spec, out=out, devices=1, progress=False, report=False)
    manifest = os.path.join(out, "manifest.json")
    with open(manifest, "wb") as fh:
        fh.write(b'{"format": "jaxquad-sweep/2", "files": {trunc')
    with pytest.raises(ConfigError, match="is not a manifest jaxquad can read .*force=True"):
        run_sweep(spec, out=out, devices=1, progress=False, resume=True)
    _same(run_sweep(spec, out=out, devices=1, progress=False, report=False, force=True), full)
    aside = [n for n in os.listdir(out) if n.startswith("manifest.json.unreadable-")]
    assert len(aside) == 1
    with open(os.path.join(out, aside[0]), "rb") as fh:
        assert fh.read() == b'{"format": "jaxquad-sweep/2", "files": {trunc'
    assert f"moved it aside to {os.path.join(out, aside[0])}" in capsys.readouterr().err


def test_sigterm_after_results_parquet_appears_then_resume_exits_0(tmp_path):
    spec = _write(tmp_path, SMALL.replace("T = 0.3", "T = 0.1"))
    out = str(tmp_path / "q")
    proc = _cli(spec, "--out", out)
    results = os.path.join(out, "results.parquet")
    deadline = time.time() + 120
    while time.time() < deadline and not os.path.exists(results) and proc.poll() is None:
        time.sleep(0.005)
    proc.send_signal(signal.SIGTERM)
    proc.wait()
    # the resume through the command line's code path, in this process (a process start
    # fewer): its exit status is main's return value
    from jaxquad.cli import main

    assert main(["sweep", spec, "--out", out, "--resume", "--no-progress"]) == 0
    with open(os.path.join(out, "manifest.json")) as fh:
        files = json.load(fh)["files"]
    assert {"results.parquet", "summary.md"} <= set(files) and len(pd.read_parquet(results)) == 12


def test_resume_of_a_finished_sweep_says_it_simulated_nothing(tmp_path, capsys):
    from jaxquad.cli.sweep import done_line

    spec = load_spec(_write(tmp_path, ONE_AXIS))
    out = str(tmp_path / "out")
    first = run_sweep(spec, out=out, devices=1, progress=False)
    assert "nothing simulated" not in capsys.readouterr().err
    with open(os.path.join(out, "summary.md")) as fh:
        ran = fh.read()
    # a finished folder that verifies: nothing rewritten (tests/test_resume_verifies.py)
    kept = run_sweep(spec, out=out, devices=1, progress=False, resume=True)
    assert "nothing simulated and nothing rewritten" in capsys.readouterr().err
    assert kept.attrs["rewritten"] is False and open(os.path.join(out, "summary.md")).read() == ran
    # asked to redraw: the table merged again and a summary that says it simulated nothing
    again = run_sweep(spec, out=out, devices=1, progress=False, resume=True, redraw=True)
    assert "jaxquad: nothing simulated: every part" in capsys.readouterr().err
    pd.testing.assert_frame_equal(first, again)
    # the closing message counts what each invocation flew
    assert (first.attrs["simulated_variants"], again.attrs["simulated_variants"]) == (3, 0)
    assert done_line(first, 1.0).startswith("3 variants in 1.0 s; ")
    assert done_line(again, 1.0).startswith("3 variants, nothing simulated")
    part = first.copy()
    part.attrs["simulated_variants"] = 1
    assert done_line(part, 2.0).startswith(
        "3 variants: 1 simulated in 2.0 s, 2 reused from parts already written; "
    )
    with open(os.path.join(out, "summary.md")) as fh:
        resumed = fh.read()
    # the run that simulated quotes its wall time and memory; the resume says it ran nothing
    assert "* wall time " in ran and "nothing simulated by this invocation" not in ran
    assert "* wall time " not in resumed and "peak RSS" not in resumed
    assert "* nothing simulated by this invocation: every part was already written" in resumed


def test_the_progress_line_after_an_interrupt_counts_the_parts_written(capsys, monkeypatch):
    from jaxquad.runs import sweep as sweep_module

    calls = []

    class FakeRun:
        plan = [np.arange(3), np.arange(3, 6), np.arange(6, 8)]
        table = pd.DataFrame({"variant": np.arange(8)})
        store = None

        def write_part(self, i):
            if i == 2:
                raise KeyboardInterrupt
            calls.append(i)

    monkeypatch.setattr(sweep_module, "_needs_run", lambda store, i, resume: True)
    with pytest.raises(KeyboardInterrupt):
        sweep_module._run_share(FakeRun(), 0, 1, False, True, None)
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert calls == [0, 1] and " 6/8 variants " in last
