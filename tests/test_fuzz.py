"""Fuzzed specs: every mutation of a valid spec either parses or is refused with one line.

Each spec below is a valid study with one value replaced by a value of the wrong type or out
of range (seeded, so the same specs every run). Parsing runs no simulation, so the whole
campaign takes a second or two; what it checks is that no mutation ends in a traceback (an
exception other than :class:`~jaxquad.errors.ConfigError`) and that every refusal is one
line naming the key.
"""

import copy
import math
import random

import pytest

from jaxquad.errors import ConfigError
from jaxquad.spec.sweep import parse_spec

BASE = {
    "name": "fuzz",
    "description": "a valid study",
    "law": "equivalent",
    "reference": "attitude",
    "T": 1.0,
    "dt": 1e-3,
    "dt_ctrl": 2e-3,
    "x64": False,
    "seed": 3,
    "chunk": 64,
    "stability": True,
    "stability_q": 0.5,
    "stability_box": {"angle": 0.25, "rate": 1.0, "param_spread": 0.1},
    "fixed": {"plant.w_max": 900.0},
    "grid": {
        "gains.z.lambda": {"linspace": [5.0, 80.0, 3]},
        "gains.z.alpha": {"logspace": [-1.0, 1.0, 2]},
        "settings.dt_ctrl": [1e-3, 2e-3],
    },
    "montecarlo": {
        "samples": 4,
        "sampler": "random",
        "sensitivity": False,
        "fields": {
            "plant.m": {"dist": "uniform", "low": 0.7, "high": 1.3, "relative": True},
            "plant.k1": {
                "dist": "truncnormal",
                "mean": 1.0,
                "std": 0.1,
                "low": 0.5,
                "high": 1.5,
                "relative": True,
            },
        },
    },
    "report": {
        "index": "z.ISE",
        "heatmaps": ["z.ISE", "phi.ITAE"],
        "axes": ["gains.z.lambda", "gains.z.alpha"],
        "statistic": "mean",
        "tolerance": 0.05,
    },
}

BAD_VALUES = [True, False, "a", "", [1, 2], ["a", 2, 3], {"x": 1}, 1e308, -1, 0, math.nan,
              math.inf, 2**63 - 1, 10**9, 1.5, {"values": 5}]  # fmt: skip


def _paths(tree, prefix=()):
    """Every (path to a value) in the spec, tables included."""
    for k, v in tree.items():
        yield (*prefix, k)
        if isinstance(v, dict):
            yield from _paths(v, (*prefix, k))


def _mutated(seed: int):
    rng = random.Random(seed)
    spec = copy.deepcopy(BASE)
    path = rng.choice(list(_paths(BASE)))
    node = spec
    for k in path[:-1]:
        node = node[k]
    value = rng.choice(BAD_VALUES)
    node[path[-1]] = value
    return spec, f"{'.'.join(map(str, path))} = {value!r}"


MUTATIONS = [_mutated(seed) for seed in range(200)]


def test_the_base_spec_is_valid():
    parse_spec(copy.deepcopy(BASE), "fuzz.toml")


@pytest.mark.parametrize("spec,what", MUTATIONS, ids=[w[:60] for _, w in MUTATIONS])
def test_a_mutated_spec_parses_or_is_refused_in_one_line(spec, what):
    try:
        parse_spec(spec, "fuzz.toml")
    except ConfigError as exc:
        message = str(exc)
        assert "\n" not in message and message.startswith("fuzz.toml: "), message
        assert len(message) < 400, message


def _with(path: str, value):
    spec = copy.deepcopy(BASE)
    node, *keys = spec, *path.split("/")
    for k in keys[:-1]:
        node = node[k]
    node[keys[-1]] = value
    return spec


# (path in the spec, value, text the one-line error must contain): values that used to be
# accepted with a wrong meaning, or to fail after the sweep had run
REFUSED = [
    ("x64", "no", "x64: value 'no' is not a boolean"),
    ("stability", "false", "stability: value 'false' is not a boolean"),
    ("x64", [True], "x64: value [True] is not a boolean"),
    ("dt", True, "dt: value True is not a number"),
    ("T", "five", "T: value 'five' is not a number"),
    ("T", 1e308, "T: value 1e+308 is out of range"),
    ("dt_ctrl", 1e308, "dt_ctrl: value 1e+308 is out of range"),
    ("T", 1e6, "plant steps is out of range"),
    ("montecarlo/samples", True, "samples: value True is out of range"),
    ("montecarlo/samples", 2**63 - 1, "samples: value 9223372036854775807 is out of range"),
    ("montecarlo/samples", 10**9, "samples: value 1000000000 is out of range"),
    ("montecarlo/sensitivity", "yes", "sensitivity: value 'yes' is not a boolean"),
    ("montecarlo/fields/plant.m/low", "0.7", "low = '0.7' is not a number"),
    ("montecarlo/fields/plant.m/relative", "true", "relative = 'true' is not a boolean"),
    ("description", 5, "description: must be a string"),
    ("grid/gains.z.lambda", {"linspace": ["a", 2, 3]}, "linspace needs [start, stop, num]"),
    ("grid/gains.z.lambda", {"values": 5}, "values = 5 is not a list"),
    ("report/tolerance", "a", "tolerance: value 'a' is out of range"),
    ("report/tolerance", math.nan, "tolerance: value nan is out of range"),
    ("report/tolerance", -1.0, "tolerance: value -1.0 is out of range"),
    ("report/tolerance", math.inf, "tolerance: value inf is out of range"),
    ("report/heatmaps", 5, "heatmaps: value 5 is not a list of strings"),
    ("report/heatmaps", ["z.ISEE"], "[report] heatmaps: unknown index 'z.ISEE'"),
    ("report/axes", 5, "axes: value 5 is not a list of strings"),
    ("report/index", ["z.ISE"], "index: value ['z.ISE'] is not a string"),
    ("stability_box/param_spread", 1.5, "param_spread: value 1.5 is out of range"),
    ("report/replay", 11, "replay: value 11 is out of range; allowed: integer 0 .. 10"),
    ("report/replay", True, "replay: value True is out of range"),
]


@pytest.mark.parametrize("path,value,text", REFUSED, ids=[f"{p}={v!r}" for p, v, _ in REFUSED])
def test_a_wrong_type_or_range_is_refused_naming_the_key(path, value, text):
    with pytest.raises(ConfigError) as exc:
        parse_spec(_with(path, value), "fuzz.toml")
    assert text in str(exc.value)
    assert "\n" not in str(exc.value)


def test_a_value_that_vanishes_in_float32_is_refused_before_the_run():
    from jaxquad import Params, Settings, simulate, with_values

    with pytest.raises(ConfigError, match=r"plant.m: value 1e-50 \(float32: 0.0\)"):
        simulate(with_values(Params(), {"plant.m": 1e-50}), Settings(T=0.01))
