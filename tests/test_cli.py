"""The command line, in-process (same code path as the console script)."""

import json
import subprocess
import sys

from jaxquad.cli import main

# half-second flights have not settled: judged with a loose tolerance, so that exit 0 means
# "flew and converged" (the tests here check other things; test_convergence.py judges)
FAST = ["--T", "0.5", "--x64", "--tolerance", "1"]


def test_json_has_the_contract_keys(capsys):
    assert (
        main(["simulate", "--json", *FAST, "--set", "plant.m=0.55", "--set", "gains.z.lambda=40"])
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert set(out) >= {"metrics", "peak_rpm", "diverged", "t_diverged", "final_error"}
    for ch in ("z", "phi", "theta", "psi"):
        assert set(out["metrics"][ch]) >= {
            "ISE",
            "IAE",
            "ITSE",
            "ITAE",
            "MSE",
            "effort",
            "peak_u",
            "chattering",
        }
    assert out["diverged"] is False and out["t_diverged"] is None
    # provenance: the resolved settings and what --set changed, under the names users write
    assert out["settings"]["T"] == 0.5 and out["settings"]["x64"] is True
    assert out["overrides"] == {"plant.m": 0.55, "gains.z.lambda": 40.0}


def test_set_changes_the_result(capsys):
    main(["simulate", "--json", *FAST])
    base = json.loads(capsys.readouterr().out)
    main(["simulate", "--json", *FAST, "--set", "model.k3=0.1"])
    other = json.loads(capsys.readouterr().out)
    assert other["metrics"]["z"]["ISE"] != base["metrics"]["z"]["ISE"]


def test_table_output_and_plot(tmp_path, capsys):
    png = tmp_path / "run.png"
    assert main(["simulate", *FAST, "--plot", str(png)]) == 0
    text = capsys.readouterr().out
    assert "channel" in text and "ISE" in text and "peak rotor speed" in text
    assert png.stat().st_size > 10_000


def test_bad_key_and_value_exit_2_with_one_line(capsys):
    assert main(["simulate", "--set", "plant.mass=1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "plant.mass: unknown key 'mass'" in err[0]
    assert main(["simulate", "--set", "plant.m=-1"]) == 2
    assert "plant.m: value -1.0 is out of range; allowed: > 0" in capsys.readouterr().err
    assert main(["simulate", "--dt", "0.3"]) == 2
    assert "settings.dt" in capsys.readouterr().err


def test_console_script_prints_no_traceback():
    proc = subprocess.run(
        [sys.executable, "-m", "jaxquad.cli", "simulate", "--law", "pid"],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_gains_file_written_by_the_tuner_is_read_by_simulate_and_sweeps(tmp_path, capsys):
    import numpy as np

    from jaxquad.spec.sweep import load_spec
    from jaxquad.tuning.gains_file import write_gains_toml

    path = tmp_path / "gains.toml"
    write_gains_toml(["gains.z.lam", "gains.phi.alpha"], np.array([22.5, 7.0]), str(path))
    assert main(["simulate", "--json", *FAST, "--gains", str(path)]) == 0
    tuned = json.loads(capsys.readouterr().out)
    main(["simulate", "--json", *FAST])
    default = json.loads(capsys.readouterr().out)
    assert tuned["metrics"]["z"]["ISE"] != default["metrics"]["z"]["ISE"]
    spec = tmp_path / "s.toml"
    spec.write_text('gains_file = "gains.toml"\n[grid]\n"plant.m" = [0.5]\n')
    g = load_spec(str(spec)).base.gains
    assert (g.z.lam, g.phi.alpha, g.theta.lam) == (22.5, 7.0, 15.0)
    assert main(["simulate", "--gains", str(tmp_path / "missing.toml")]) == 2


def test_json_of_a_nonfinite_run_is_strict_json(capsys):
    # a diverged vehicle is a result (printed) with its own exit status, so scripts can tell
    assert main(["simulate", "--json", "--T", "0.5", "--set", "gains.phi.alpha=1e30"]) == 3
    text = capsys.readouterr().out

    def refuse(name):
        raise AssertionError(f"non-standard JSON constant {name}")

    out = json.loads(text, parse_constant=refuse)
    assert out["diverged"] is True and out["reason"].startswith("non-finite state (")
    assert all(v is not None for m in out["metrics"].values() for v in m.values())


def _one_line_error(capsys, *needles):
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("jaxquad: error: "), err
    for needle in needles:
        assert needle in err, err


def test_empty_or_unwritable_output_files_are_refused_before_the_run(tmp_path, capsys):
    assert main(["simulate", *FAST, "--plot="]) == 2
    _one_line_error(capsys, "--plot: empty file name")
    assert main(["simulate", *FAST, "--gains="]) == 2
    _one_line_error(capsys, "--gains: empty file name")
    missing = tmp_path / "no-such-folder" / "plot.png"
    assert main(["simulate", *FAST, "--plot", str(missing)]) == 2
    _one_line_error(capsys, "does not exist")
    assert main(["simulate", *FAST, "--plot", str(tmp_path)]) == 2
    _one_line_error(capsys, "is a folder")
    assert list(tmp_path.iterdir()) == []


def test_a_key_the_reference_does_not_read_is_refused(capsys):
    assert main(["simulate", *FAST, "--set", "ref.v=1"]) == 2
    _one_line_error(capsys, "ref.v: not read by reference 'attitude'")
    assert main(["simulate", *FAST, "--reference", "hover", "--set", "ref.phi=0.1"]) == 2
    _one_line_error(capsys, "(it reads: ref.z)")
    assert main(["simulate", *FAST, "--set", "outer.kp_xy=2"]) == 2
    _one_line_error(capsys, "the outer loop flies only position references")


def test_keys_prints_the_settable_keys_and_refuses_an_unknown_prefix(capsys):
    assert main(["keys", "plant.m"]) == 0
    out = capsys.readouterr().out
    assert "plant.m" in out and "kg" in out and "> 0" in out
    assert main(["keys", "nope"]) == 2
    _one_line_error(capsys, "no key starts with 'nope'")


def test_gains_file_records_what_it_was_tuned_for_and_simulate_warns_on_another_law(
    tmp_path, capsys
):
    import numpy as np

    from jaxquad.tuning.gains_file import write_gains_toml

    path = tmp_path / "gains.toml"
    tuned_for = {"controller": "st-paper", "reference": "attitude", "spec": "x.toml"}
    write_gains_toml(["gains.z.lam"], np.array([22.5]), str(path), tuned_for=tuned_for)
    assert '[tuned_for]\ncontroller = "st-paper"' in path.read_text()
    assert main(["simulate", "--json", *FAST, "--gains", str(path)]) == 0
    captured = capsys.readouterr()
    assert "was tuned for the 'st-paper' controller; running 'st-equivalent'" in captured.err
    assert json.loads(captured.out)["gains_file"] == str(path)
    assert main(["simulate", "--json", *FAST, "--law", "paper", "--gains", str(path)]) == 0
    assert "warning" not in capsys.readouterr().err


def test_trajectory_file_holds_every_control_sample(tmp_path, capsys):
    import numpy as np
    import pandas as pd

    # (FAST's flight, recorded: the program the plot test above compiles)
    for name in ("tr.csv", "tr.parquet"):
        path = tmp_path / name
        assert main(["simulate", *FAST, "--trajectory", str(path)]) == 0
        frame = pd.read_csv(path) if name.endswith(".csv") else pd.read_parquet(path)
        # T / dt = 0.5 s / 1 ms control samples
        assert len(frame) == 500 and {"t", "z", "u.z", "sigma.phi", "w4"} <= set(frame)
        # the attitude reference (eq 3.17) recorded at each sample time
        np.testing.assert_allclose(frame["r.z"], 0.5 + frame["t"], rtol=0, atol=1e-12)
        np.testing.assert_allclose(frame["r.phi"], 0.174 * np.sin(frame["t"]), atol=1e-12)
    assert main(["simulate", "--T", "0.05", "--trajectory", str(tmp_path / "t.txt")]) == 2
    _one_line_error(capsys, "allowed: FILE.csv, FILE.parquet")
