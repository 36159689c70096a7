"""Strict specs and physical vehicles: every wrong value of a tuning, falsification or
comparison spec (a wrong type, a non-finite number, an empty or repeated list, a count
given as a bool or a float, a budget beyond its limit) and every vehicle that cannot exist
(a negative total mass or inertia, a denormal or overflowing value in the run's dtype) is
one ConfigError naming the spec file and the key, before any compute or any folder. Parsing
only: no rollout runs here."""

import copy
import glob
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from tiny_tuning import tiny_tune_raw

from jaxquad.cli import main
from jaxquad.errors import ConfigError
from jaxquad.physics.param_keys import with_values
from jaxquad.physics.params import Params, validate
from jaxquad.spec.sweep import load_spec, parse_spec
from jaxquad.spec.tune import load_tune_spec, parse_tune_spec
from jaxquad.spec.values import read_toml
from jaxquad.studies.compare import load_compare_spec, parse_compare_spec
from jaxquad.studies.falsify_spec import check_methods, load_falsify_spec, parse_falsify_spec


def _set(raw: dict, path: str, value) -> dict:
    """``raw`` with the value at ``a/b/c`` replaced (tables made on the way)."""
    raw = copy.deepcopy(raw)
    node, *keys = raw, *path.split("/")
    for k in keys[:-1]:
        node = node.setdefault(k, {})
    node[keys[-1]] = value
    return raw


def _refused(parse, raw: dict, name: str, text: str) -> str:
    with pytest.raises(ConfigError) as exc:
        parse(raw, name)
    message = str(exc.value)
    assert message.startswith(f"{name}: "), message
    assert text in message, message
    assert "\n" not in message and len(message) < 400, message
    return message


# ----------------------------------------------------------------------------- tuning
# (path in the spec, value, text the error must hold: the key, and the range where it has one)
TUNE_REFUSED = [
    ("tune/cvar_level", "0.8", "[tune] cvar_level: value '0.8' is out of range; allowed: in [0, 1)"),
    ("tune/cvar_level", math.nan, "[tune] cvar_level: value nan is out of range"),
    ("tune/cvar_level", 1.0, "[tune] cvar_level: value 1.0 is out of range"),
    ("tune/cvar_level", True, "[tune] cvar_level: value True is out of range"),
    ("tune/channels", 5, "[tune] channels: value 5 is not a list"),
    ("tune/channels", "z", "[tune] channels: value 'z' is not a list"),
    ("tune/channels", [], "[tune] channels: empty list"),
    ("tune/channels", ["z", "z"], "[tune] channels: channel 'z' is listed twice"),
    ("tune/channels", ["q"], "[tune] channels: unknown channel 'q'; allowed: z, phi, theta, psi"),
    ("tune/channels", ["z", 1], "[tune] channels: value ['z', 1] is not a list"),
    ("tune/gains", [], "[tune] gains: empty list"),
    ("tune/gains", "lambda", "[tune] gains: value 'lambda' is not a list"),
    ("tune/gains", ["alpha", "alpha"], "[tune] gains: gain 'alpha' is listed twice"),
    ("tune/optimizer", "__name__", "[tune] optimizer: unknown optax optimiser '__name__'"),
    ("tune/optimizer", "chain", "[tune] optimizer: unknown optax optimiser 'chain'"),
    ("tune/optimizer", "tree_utils", "[tune] optimizer: unknown optax optimiser 'tree_utils'"),
    ("tune/optimizer", "adamm", "[tune] optimizer: unknown optax optimiser 'adamm'"),
    ("tune/optimizer", 5, "[tune] optimizer: unknown optax optimiser 5"),
    ("tune/steps", True, "[tune] steps: value True is out of range; allowed: integer 1 .. 100_000"),
    ("tune/steps", 1.5, "[tune] steps: value 1.5 is out of range"),
    ("tune/steps", 10**9, "[tune] steps: value 1000000000 is out of range"),
    ("tune/patience", True, "[tune] patience: value True is out of range; allowed: integer >= 1"),
    ("tune/init_candidates", True, "[tune] init_candidates: value True is out of range"),
    ("tune/init_candidates", -1, "[tune] init_candidates: value -1 is out of range"),
    ("tune/init_candidates", 2.0, "[tune] init_candidates: value 2.0 is out of range"),
    ("tune/learning_rate", math.inf, "[tune] learning_rate: value inf is out of range; allowed: finite, > 0"),
    ("tune/learning_rate", math.nan, "[tune] learning_rate: value nan is out of range"),
    ("tune/learning_rate", 0, "[tune] learning_rate: value 0 is out of range"),
    ("tune/learning_rate", "0.1", "[tune] learning_rate: value '0.1' is out of range"),
    ("tune/learning_rate", True, "[tune] learning_rate: value True is out of range"),
    ("tune/clip", math.inf, "[tune] clip: value inf is out of range"),
    ("tune/eps_start", math.nan, "[tune] eps_start: value nan is out of range"),
    ("tune/eps_end", -1.0, "[tune] eps_end: value -1.0 is out of range"),
    ("tune/random_search_box", math.inf, "[tune] random_search_box: value inf is out of range"),
    ("tune/min_improvement", math.nan, "[tune] min_improvement: value nan is out of range; allowed: finite, >= 0"),
    ("tune/stability_weight", math.inf, "[tune] stability_weight: value inf is out of range"),
    ("tune/diverged_penalty", math.nan, "[tune] diverged_penalty: value nan is out of range"),
    ("tune/backtrack_factor", True, "[tune] backtrack_factor: value True is out of range; allowed: in (0, 1)"),
    ("tune/backtrack_factor", 1.0, "[tune] backtrack_factor: value 1.0 is out of range"),
    ("tune/resample", 1, "[tune] resample: value 1 is not a boolean"),
    ("tune/backtrack", "false", "[tune] backtrack: value 'false' is not a boolean"),
    ("tune/statistic", 5, "[tune] statistic: unknown value 5; allowed: mean, cvar"),
    ("tune/gradient", ["smooth"], "[tune] gradient: unknown value ['smooth']"),
    ("heldout/samples", "x", "[heldout] samples: value 'x' is out of range; allowed: integer 1 .. 10_000_000"),
    ("heldout/samples", 0, "[heldout] samples: value 0 is out of range"),
    ("heldout/samples", 1.5, "[heldout] samples: value 1.5 is out of range"),
    ("heldout/samples", True, "[heldout] samples: value True is out of range"),
    ("heldout/samples", 10**9, "[heldout] samples: value 1000000000 is out of range"),
    ("objective/z/ITAE", math.nan, "[objective.z] ITAE: value nan is out of range; allowed: finite, >= 0"),
    ("objective/z/ITAE", math.inf, "[objective.z] ITAE: value inf is out of range"),
    ("objective/z/ITAE", -1.0, "[objective.z] ITAE: value -1.0 is out of range"),
    ("objective/z/ITAE", True, "[objective.z] ITAE: value True is out of range"),
    ("objective/z/ITAE", "1", "[objective.z] ITAE: value '1' is out of range"),
    ("objective", {"z": {"ITAE": 0.0}}, "[objective]: empty or all zero"),
    ("objective", 5, "[objective]: must be a table"),
    ("tune", 5, "[tune]: must be a table"),
    ("heldout", [1], "[heldout]: must be a table"),
    ("gains_file", 5, "gains_file: a file name (relative to the spec); got 5"),
    ("gains_file", "", "gains_file: a file name"),
]  # fmt: skip


@pytest.mark.parametrize(
    "path,value,text", TUNE_REFUSED, ids=[f"{p}={v!r}" for p, v, _ in TUNE_REFUSED]
)
def test_a_wrong_tuning_value_is_refused_naming_the_key(path, value, text):
    _refused(parse_tune_spec, _set(tiny_tune_raw(), path, value), "t.toml", text)


def test_the_valid_tuning_values_near_the_limits_are_kept():
    raw = tiny_tune_raw(
        steps=100_000, cvar_level=0, init_candidates=0, learning_rate=1, optimizer="sgd"
    )
    raw = _set(_set(raw, "heldout/samples", 1), "objective/phi/ITAE", 0.0)
    spec = parse_tune_spec(raw, "t.toml")
    assert spec.options.steps == 100_000 and spec.options.optimizer == "sgd"
    assert spec.heldout_samples == 1 and spec.weights["phi"] == {"ITAE": 0.0}
    assert spec.options.channels == ("z", "phi")


# ----------------------------------------------------------------------------- falsification
def _falsify_raw() -> dict:
    return {
        "controller": "st-equivalent",
        "reference": "attitude",
        "T": 0.2,
        "dt": 1e-3,
        "seed": 4,
        "falsify": {"budget": 24, "screen": 8, "starts": 2, "learning_rate": 0.2},
        "objective": {"z": {"ITAE": 1.0}},
        "box": {"plant.m": {"low": 0.7, "high": 1.3, "relative": True}},
    }


FALSIFY_REFUSED = [
    ("falsify/budget", 10**9, "[falsify] budget: value 1000000000 is out of range; allowed: integer 1 .. 1_000_000"),
    ("falsify/budget", 1e9, "[falsify] budget: value 1000000000.0 is out of range"),
    ("falsify/budget", True, "[falsify] budget: value True is out of range"),
    ("falsify/screen", 8.0, "[falsify] screen: value 8.0 is out of range"),
    ("falsify/starts", 1.5, "[falsify] starts: value 1.5 is out of range"),
    ("falsify/keep", 0, "[falsify] keep: value 0 is out of range"),
    ("falsify/learning_rate", math.inf, "[falsify] learning_rate: value inf is out of range; allowed: finite, > 0"),
    ("falsify/eps", math.nan, "[falsify] eps: value nan is out of range"),
    ("falsify/diverged_penalty", "100", "[falsify] diverged_penalty: value '100' is out of range"),
    ("objective/z/ITAE", math.nan, "[objective.z] ITAE: value nan is out of range"),
    ("objective/z/ITAE", math.inf, "[objective.z] ITAE: value inf is out of range"),
    ("objective/z/ITAE", 0, "[objective]: empty or all zero"),
    ("falsify", 5, "[falsify]: must be a table"),
    ("fixed", 5, "[fixed]: must be a table"),
    ("fixed", "plant.m", "[fixed]: must be a table"),
    ("gains_file", 5, "gains_file: a file name"),
]  # fmt: skip


@pytest.mark.parametrize(
    "path,value,text", FALSIFY_REFUSED, ids=[f"{p}={v!r}" for p, v, _ in FALSIFY_REFUSED]
)
def test_a_wrong_falsification_value_is_refused_naming_the_key(path, value, text):
    _refused(parse_falsify_spec, _set(_falsify_raw(), path, value), "f.toml", text)


@pytest.mark.parametrize(
    "methods,text",
    [
        ([], "--methods: empty list"),
        (["gradient", "gradient"], "--methods: method 'gradient' is listed twice"),
        (["sampling"], "--methods: unknown method 'sampling'; allowed: montecarlo, gradient"),
    ],
)
def test_the_methods_are_a_non_empty_list_of_distinct_methods(methods, text):
    with pytest.raises(ConfigError, match=text):
        check_methods(methods)
    assert check_methods(["cmaes", "montecarlo"]) == ("cmaes", "montecarlo")


# ----------------------------------------------------------------------------- comparison
def _compare_raw(tmp_path, **compare) -> dict:
    # a tiny tuning spec as TOML, by hand (no TOML writer in the stdlib): how to tune only,
    # the plants and settings are the comparison's population's (seeds 13, 14, 15, 1013 +
    # k: not the population's 5)
    lines = ["seed = 13", "x64 = true", "[tune]", "steps = 1", "[objective.z]", "ITAE = 1.0",
             "[montecarlo]", "samples = 2", "[heldout]", "samples = 2"]  # fmt: skip
    (tmp_path / "tune.toml").write_text("\n".join(lines) + "\n")
    table = {"controllers": ["smc-sat"], "dt_ctrl": [1e-3, 2e-3], "tune": "tune.toml", **compare}
    return {
        "T": 0.2,
        "seed": 5,
        "montecarlo": {
            "samples": 4,
            "fields": {"plant.m": {"dist": "uniform", "low": 0.8, "high": 1.2, "relative": True}},
        },
        "compare": table,
    }


@pytest.mark.parametrize(
    "change,text",
    [
        ({"controllers": "smc"}, "[compare] controllers: value 'smc' is not a list"),
        ({"controllers": ["smc", "smc"]}, "[compare] controllers: controller 'smc' is listed twice"),
        ({"dt_ctrl": [1e-3, 1e-3]}, "[compare] dt_ctrl: 0.001 is listed twice"),
        ({"dt_ctrl": [True]}, "[compare] dt_ctrl: value True is out of range"),
        ({"dt_ctrl": [math.nan]}, "[compare] dt_ctrl: value nan is out of range"),
        ({"tune": ""}, "[compare] tune: the tuning spec's file name"),
    ],
)  # fmt: skip
def test_a_wrong_comparison_value_is_refused_naming_the_key(tmp_path, change, text):
    _refused(parse_compare_spec, _compare_raw(tmp_path, **change), "c.toml", text)


def test_a_valid_comparison_spec_parses(tmp_path):
    spec = parse_compare_spec(_compare_raw(tmp_path), str(tmp_path / "c.toml"))
    assert spec.controllers == ("smc-sat",) and spec.dt_ctrl == (1e-3, 2e-3)


# ----------------------------------------------------------------------------- physics
@pytest.mark.parametrize(
    "values,dtype,text",
    [
        ({"payload.m": -1.0}, np.float32, "payload.m: value -1.0 leaves a true mass plant.m + "
         "payload.m = -0.5 kg from payload.t on; allowed: payload.m > -plant.m = -0.5"),
        ({"payload.m": -0.5}, np.float64, "payload.m: value -0.5 leaves a true mass"),
        ({"payload.Ixx": -0.01}, np.float32, "payload.Ixx: value -0.01 leaves a true inertia Ixx"),
        ({"payload.Iyy": -0.005}, np.float32, "payload.Iyy: value -0.005 leaves"),
        ({"payload.Izz": -1.0}, np.float32, "payload.Izz: value -1.0 leaves"),
        ({"plant.m": np.array([0.5, 0.3]), "payload.m": -0.4}, np.float32,
         "payload.m: value -0.4 (variant 1) leaves a true mass"),
        ({"plant.m": 1e-45}, np.float32, "plant.m: value 1e-45 is not a normal float32 number "
         "(a denormal); allowed: > 0, with |value| in [1.1754944e-38, 3.4028235e+38] or 0"),
        ({"gains.z.alpha": 1e-40}, np.float32, "gains.z.alpha: value 1e-40 is not a normal"),
        ({"plant.m": 1e-310}, np.float64, "plant.m: value 1e-310 is not a normal float64"),
        ({"plant.w_max": 1e39}, np.float32, "plant.w_max: value 1e+39 is not a normal float32 "
         "number (an overflow)"),
        ({"plant.m": 1e-50}, np.float32, "plant.m: value 1e-50 (float32: 0.0) is out of range"),
    ],
)  # fmt: skip
def test_a_vehicle_that_cannot_exist_is_refused(values, dtype, text):
    with pytest.raises(ConfigError) as exc:
        validate(with_values(Params(), values), dtype)
    assert text in str(exc.value)


@pytest.mark.parametrize(
    "values,dtype",
    [
        ({"payload.m": 0.3, "payload.Ixx": -0.004}, np.float32),  # a drop that leaves some
        ({"plant.m": 1e-45}, np.float64),  # normal in float64
        ({"plant.w_max": 1e39}, np.float64),
        ({"plant.w_max": math.inf}, np.float32),  # inf: no limit, not an overflow
        ({"gains.z.alpha": 0.0, "init.phi": -0.0}, np.float32),  # zeros are exact
    ],
)
def test_a_vehicle_that_exists_is_kept(values, dtype):
    validate(with_values(Params(), values), dtype)


def _sweep_raw(**extra) -> dict:
    return {"T": 0.02, "dt": 1e-3, "grid": {"gains.z.lambda": [30.0, 40.0]}, **extra}


SWEEP_REFUSED = [
    ({"fixed": {"payload.m": -1.0}}, "[fixed] payload.m: value -1.0 leaves a true mass"),
    ({"fixed": {"payload.Izz": -0.02}}, "[fixed] payload.Izz: value -0.02 leaves"),
    ({"fixed": {"plant.m": 1e-45}}, "[fixed] plant.m: value 1e-45 is not a normal float32"),
    ({"fixed": {"plant.b": 1e39}}, "[fixed] plant.b: value 1e+39 (float32: inf) is out of range"),
    ({"grid": {"payload.m": [-0.1, -0.6]}}, "[grid] payload.m: value -0.6 (variant 1) leaves"),
    ({"grid": {"plant.m": [0.5, 1e-45]}}, "[grid] plant.m: value 1e-45 (variant 1) is not a normal"),
    ({"fixed": {"payload.m": -0.2}, "montecarlo": {"samples": 2, "fields": {
        "plant.m": {"dist": "uniform", "low": 0.1, "high": 1.0}}}},
     "[montecarlo.fields] plant.m: uniform can produce values in [0.1, 1]"),
    ({"grid": {"plant.m": [0.3, 0.5]}, "montecarlo": {"samples": 2, "fields": {
        "payload.m": {"dist": "uniform", "low": -0.4, "high": 0.0}}}},
     "[montecarlo.fields] payload.m: the smallest plant.m (0.3) plus the smallest payload.m "
     "(-0.4) is -0.1"),
    ({"fixed": {"payload.m": -0.1}, "montecarlo": {"samples": 2, "fields": {
        "plant.m": {"dist": "lognormal", "median": 0.5, "sigma": 0.1}}}},
     "[montecarlo.fields] plant.m: lognormal can produce values in [0, inf]"),
    ({"montecarlo": {"samples": 2, "fields": {
        "payload.m": {"dist": "normal", "mean": 0.0, "std": 0.1}}}},
     "[montecarlo.fields] payload.m: normal can produce values in [-inf, inf]"),
    ({"fixed": {"payload.m": 0.1}, "montecarlo": {"samples": 2, "fields": {
        "payload.t": {"dist": "uniform", "low": 0.0, "high": 1.0}}}},
     "[montecarlo.fields] payload.t: value 1.0 (variant 1) is out of range; allowed: in [0, T = 0.02] s"),
    ({"montecarlo": {"samples": 2, "fields": {
        "plant.m": {"dist": "uniform", "low": 1e-46, "high": 1.0}}}},
     "[montecarlo.fields] plant.m: uniform can produce values in [1e-46, 1]"),
]  # fmt: skip


@pytest.mark.parametrize("extra,text", SWEEP_REFUSED, ids=[t[:50] for _, t in SWEEP_REFUSED])
def test_a_sweep_of_impossible_vehicles_is_refused_at_parse_time(extra, text):
    raw = _sweep_raw()
    for k, v in extra.items():
        raw[k] = {**raw.get(k, {}), **v} if k == "grid" else v
    _refused(parse_spec, raw, "s.toml", text)


def test_float64_specs_keep_what_float32_cannot_hold():
    spec = parse_spec(_sweep_raw(x64=True, fixed={"plant.m": 1e-45 * 1e40}), "s.toml")
    assert spec.base.plant.m == pytest.approx(1e-5)
    parse_spec(_sweep_raw(x64=True, fixed={"gains.z.alpha": 1e-40}), "s.toml")
    parse_spec(_sweep_raw(fixed={"payload.m": -0.4, "payload.Ixx": 0.01}), "s.toml")


def test_tuning_and_falsification_plants_are_checked_for_their_mass_before_anything_runs():
    raw = _set(tiny_tune_raw(), "fixed", {"payload.m": -0.45})  # plant.m 0.4 .. 0.6
    _refused(parse_tune_spec, raw, "t.toml", "[montecarlo.fields] plant.m: uniform can produce")
    raw = _set(_falsify_raw(), "fixed", {"payload.m": -0.4})  # plant.m 0.35 .. 0.65
    _refused(parse_falsify_spec, raw, "f.toml", "plant.m: uniform can produce values")


def test_a_sweep_whose_drawn_table_fails_at_one_sample_time_never_creates_its_folder(tmp_path):
    from jaxquad.runs.sweep import run_sweep

    # a latency of 5 samples fits the horizon at dt_ctrl = 1e-3 (20 samples), not at 5e-3 (4)
    raw = _sweep_raw(grid={"settings.dt_ctrl": [1e-3, 5e-3], "sensor.latency": [0.0, 5.0]})
    spec = parse_spec(raw, str(tmp_path / "s.toml"))
    out = tmp_path / "out"
    with pytest.raises(
        ConfigError,
        match=r"s.toml: \[grid\]: settings.dt_ctrl = 0.005: .*"
        r"latency_buffer < the 4 control samples",
    ):
        run_sweep(spec, out=str(out), progress=False, report=False)
    assert not out.exists()


# ----------------------------------------------------------------------------- the shipped specs
def _comparison_of(path: str) -> str | None:
    """The shipped comparison spec whose ``[compare] tune`` is ``path``: such a tuning spec
    says how to tune, its plants are the comparison's, so it loads through the comparison."""
    for spec in glob.glob(os.path.join(os.path.dirname(path), "*.toml")):
        tune = read_toml(spec).get("compare", {}).get("tune")
        if tune and os.path.samefile(os.path.join(os.path.dirname(spec), tune), path):
            return spec
    return None


def _loader(path: str):
    raw = read_toml(path)
    if "compare" in raw:
        return load_compare_spec
    comparison = _comparison_of(path)
    if comparison:
        return lambda _: load_compare_spec(comparison)
    if "box" in raw:
        return load_falsify_spec
    if "tune" in raw or "objective" in raw:
        return load_tune_spec
    return load_spec


SHIPPED = sorted(glob.glob(os.path.join(os.path.dirname(__file__), "..", "sweeps", "*.toml")))


@pytest.mark.parametrize("path", SHIPPED, ids=[os.path.basename(p) for p in SHIPPED])
def test_every_shipped_spec_still_loads(path):
    _loader(path)(path)


# ----------------------------------------------------------------------------- the command line
def _write(path, text: str) -> str:
    path.write_text(text)
    return str(path)


def test_the_command_line_refuses_before_any_folder(tmp_path, capsys):
    out = tmp_path / "out"
    tune = _write(
        tmp_path / "t.toml",
        open("sweeps/tune_equivalent.toml")
        .read()
        .replace("cvar_level = 0.8", 'cvar_level = "0.8"'),
    )
    sweep = _write(tmp_path / "s.toml", 'T = 0.02\n[fixed]\n"plant.m" = 1e-45\n[grid]\n'
                   '"gains.z.lambda" = [30.0]\n')  # fmt: skip
    cases = [
        (["tune", tune, "--out", str(out)], "t.toml: [tune] cvar_level: value '0.8'"),
        (["sweep", sweep, "--out", str(out)], "s.toml: [fixed] plant.m: value 1e-45 is not"),
        (["falsify", "sweeps/falsify_equivalent.toml", "--methods", "", "--out", str(out)],
         "--methods: empty list"),
        (["falsify", "sweeps/falsify_equivalent.toml", "--methods", "cmaes,cmaes", "--out",
          str(out)], "--methods: method 'cmaes' is listed twice"),
    ]  # fmt: skip
    for argv, text in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.startswith("jaxquad: error: ") and text in err and err.count("\n") == 1, err
        assert not out.exists()


def test_a_negative_total_mass_is_refused_by_simulate_in_its_own_process():
    proc = subprocess.run(
        [sys.executable, "-m", "jaxquad.cli", "simulate", "--T", "0.01", "--set", "payload.m=-1"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.startswith("jaxquad: error: payload.m: value -1.0 leaves a true mass")
    assert proc.stdout == ""
