"""Parameter trees, dotted keys and the bad-input messages (exact text)."""

import numpy as np
import pytest

from jaxquad.errors import ConfigError
from jaxquad.physics.param_base import leaf_paths
from jaxquad.physics.param_keys import (
    canonical_key,
    gains_from_mapping,
    get,
    parse_assignments,
    with_values,
)
from jaxquad.physics.params import Params, validate
from jaxquad.sim.batch import simulate, simulate_batch
from jaxquad.sim.settings import Settings


def test_defaults_are_table_ii_and_table_i():
    p = Params()
    assert (p.plant.m, p.plant.Ixx, p.plant.Izz, p.plant.k1, p.plant.k4) == (
        0.5,
        0.005,
        0.01,
        0.3729,
        5.56e-4,
    )
    assert p.model == p.plant.__class__.__bases__[0](
        **{k: getattr(p.plant, k) for k in leaf_paths(p.model)}
    )
    assert (p.gains.z.lam, p.gains.z.alpha, p.gains.phi.lam, p.gains.psi.alpha) == (
        60.0,
        1.0,
        15.0,
        1.0,
    )
    assert p.gains.theta.c == 3.0 and p.plant.w_max == np.inf and p.plant.tau_motor == 0.0


def test_dotted_keys_and_the_lambda_alias():
    p = with_values(
        Params(),
        parse_assignments(
            [
                "plant.m=0.6",
                "model.k1=0.3",
                "gains.z.lambda=40",
                "gains.phi.alpha=3",
                "gains.psi.c=2",
                "gains.z.u_max=20",
                "plant.w_max=600",
            ]
        ),
    )
    assert get(p, "plant.m") == 0.6 and p.model.k1 == 0.3 and p.gains.z.lam == 40
    assert p.gains.phi.alpha == 3 and p.gains.psi.c == 2 and p.gains.z.u_max == 20
    assert p.plant.w_max == 600 and p.model.m == 0.5  # plant and model are separate
    assert canonical_key("gains.theta.lambda") == "gains.theta.lam"


@pytest.mark.parametrize(
    "key,value,message",
    [
        ("plant.m", -0.5, "plant.m: value -0.5 is out of range; allowed: > 0"),
        ("model.Ixx", 0.0, "model.Ixx: value 0.0 is out of range; allowed: > 0"),
        ("plant.k1", float("nan"), "plant.k1: value nan is out of range; allowed: >= 0, finite"),
        # the name users write (lambda), not the Python field (lam)
        ("gains.z.lambda", -1.0, "gains.z.lambda: value -1.0 is out of range; allowed: >= 0"),
        ("gains.phi.alpha", -2.0, "gains.phi.alpha: value -2.0 is out of range; allowed: >= 0"),
        ("gains.psi.c", 0.0, "gains.psi.c: value 0.0 is out of range; allowed: > 0"),
        (
            "plant.w_max",
            -3.0,
            "plant.w_max: value -3.0 is out of range; allowed: > 0 (inf = no limit)",
        ),
        ("init.phi", float("inf"), "init.phi: value inf is out of range; allowed: finite"),
    ],
)
def test_bad_values_name_field_value_and_range(key, value, message):
    with pytest.raises(ConfigError) as err:
        simulate(with_values(Params(), {key: value}), Settings(T=0.01))
    assert str(err.value) == message


def test_a_misspelled_gain_lists_the_names_users_write():
    with pytest.raises(ConfigError, match=r"allowed here: lambda, alpha, c, u_max"):
        parse_assignments(["gains.z.lamda=3"])


def test_a_gains_file_value_that_is_not_a_number_is_refused():
    with pytest.raises(ConfigError, match=r"gains.z.lambda: value '40' is not a number"):
        gains_from_mapping({"z": {"lambda": "40"}})
    with pytest.raises(ConfigError, match=r"gains.phi.alpha: value \{'a': 1\} is not a number"):
        gains_from_mapping({"phi": {"alpha": {"a": 1}}})


def test_bad_value_in_a_batch_names_the_variant():
    with pytest.raises(ConfigError, match=r"plant\.m: value -0\.1 \(variant 2\) is out of range"):
        simulate_batch({"plant.m": np.array([0.5, 0.4, -0.1])}, settings=Settings(T=0.01))


@pytest.mark.parametrize(
    "kwargs,message",
    [
        (
            dict(T=1.0, dt=0.3),
            "settings.dt: value 0.3 does not divide T = 1.0; allowed: T/dt a whole number",
        ),
        (
            dict(T=1.0, dt=1e-3, dt_ctrl=1.5e-3),
            "settings.dt_ctrl: value 0.0015 is not a whole multiple "
            "of dt = 0.001; allowed: dt_ctrl = k*dt, k = 1, 2, ...",
        ),
        (
            dict(dt=-1e-3),
            "settings.dt: value -0.001 is out of range; allowed: finite, > 0 and <= 1e+09",
        ),
        (
            dict(law="lqr"),
            "settings.law: unknown value 'lqr'; allowed: st-equivalent, st-paper, smc, smc-sat, "
            "pid, st-implicit, st-adaptive, equivalent, paper",
        ),
        (
            dict(controller="lqr"),
            "settings.controller: unknown value 'lqr'; allowed: st-equivalent, st-paper, smc, "
            "smc-sat, pid, st-implicit, st-adaptive",
        ),
        (
            dict(reference="circle"),
            "settings.reference: unknown value 'circle'; allowed: attitude, hover, step, "
            "helix-literal, oblique-helix-literal, helix, oblique-helix, oblique-helix-v, waypoints, "
            "hold",
        ),
    ],
)
def test_bad_settings(kwargs, message):
    with pytest.raises(ConfigError) as err:
        Settings(**kwargs)
    assert str(err.value) == message


def test_unknown_keys_list_what_is_allowed():
    with pytest.raises(ConfigError) as err:
        canonical_key("plant.mass")
    assert str(err.value).startswith("plant.mass: unknown key 'mass'; allowed here: m, l, Ixx")
    with pytest.raises(ConfigError, match="gains.z: names a group, not a value"):
        parse_assignments(["gains.z=3"])
    with pytest.raises(ConfigError, match="expected KEY=VALUE"):
        parse_assignments(["plant.m"])
    with pytest.raises(ConfigError, match="plant.m: value 'heavy' is not a number"):
        parse_assignments(["plant.m=heavy"])


def test_gains_file_layout():
    g = gains_from_mapping({"z": {"lambda": 8.0, "alpha": 4.0}, "psi": {"c": 2.0}})
    assert (g.z.lam, g.z.alpha, g.psi.c, g.phi.lam) == (8.0, 4.0, 2.0, 15.0)
    with pytest.raises(ConfigError, match="gains.yaw: unknown channel"):
        gains_from_mapping({"yaw": {"lambda": 1.0}})


def test_validate_accepts_defaults():
    validate(Params())


def test_keys_lists_every_leaf_with_its_default_unit_and_a_range_validate_enforces():
    from jaxquad.physics.keys import describe_keys

    table = describe_keys()
    assert len(table) == len(leaf_paths(Params())) and table["unit"].str.len().min() > 0
    for row in table.itertuples():
        key = canonical_key(row.key)
        assert row.default == float(np.asarray(get(Params(), key)))
        # each documented range is the one validate() enforces at its edge
        edge = {"> 0": 0.0, ">= 0": -1e-3}.get(row.allowed.split(" (")[0])
        if edge is not None:
            with pytest.raises(ConfigError, match=row.key.replace(".", r"\.")):
                validate(with_values(Params(), {key: edge}))
    from jaxquad.control.registry import CONTROLLERS

    # every gain some controller reads, and nothing else
    read = {g for c in CONTROLLERS.values() for g in c.GAINS}
    assert set(describe_keys("gains.z.")["key"]) == {f"gains.z.{g}" for g in read}
