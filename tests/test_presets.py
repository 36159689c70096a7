"""Vehicle presets: their numbers against the sources (typed here again from RotorPy's
parameter files), the X frame's mixer and its "+" equivalent, where a preset is chosen (CLI, specs, API), that user
keys override it, that ``paper`` is the default tree, and one short Crazyflie flight."""

import json
import math
from pathlib import Path

import numpy as np
import pytest
from trees import assert_trees_equal

from jaxquad.cli import main
from jaxquad.errors import ConfigError
from jaxquad.physics.params import Params
from jaxquad.physics.presets import VEHICLES, vehicle_params

# RotorPy (spencerfolk/rotorpy), rotorpy/vehicles/crazyflie_params.py and
# hummingbird_params.py, as published: arm d [m], mass, inertias, k_eta, k_m, tau_m,
# rotor_speed_max
CRAZYFLIE = dict(
    d=0.043, mass=0.03, Ixx=1.43e-5, Iyy=1.43e-5, Izz=2.89e-5, k_eta=2.3e-08, k_m=7.8e-10,
    tau_m=0.072, rotor_speed_max=2500,
)  # fmt: skip
HUMMINGBIRD = dict(
    d=0.17, mass=0.500, Ixx=3.65e-3, Iyy=3.68e-3, Izz=7.03e-3, k_eta=5.57e-06, k_m=1.36e-07,
    tau_m=0.005, rotor_speed_max=1500,
)  # fmt: skip


@pytest.mark.parametrize("name, src", [("crazyflie", CRAZYFLIE), ("hummingbird", HUMMINGBIRD)])
def test_presets_carry_their_sources_numbers_on_plant_and_model(name, src):
    p = vehicle_params(name)
    for tree in (p.plant, p.model):
        assert (tree.m, tree.Ixx, tree.Iyy, tree.Izz) == (
            src["mass"],
            src["Ixx"],
            src["Iyy"],
            src["Izz"],
        )
        assert (tree.b, tree.d) == (src["k_eta"], src["k_m"])
        assert tree.l == src["d"] and tree.frame == 1.0  # the X frame as built
        assert tree.g == 9.81
        # not in the source: left out, never Table II's values
        assert tree.Jr == 0 and all(getattr(tree, f"k{i}") == 0 for i in range(1, 7))
    assert (p.plant.w_max, p.plant.tau_motor) == (src["rotor_speed_max"], src["tau_m"])
    assert "RotorPy" in VEHICLES[name].source


def test_crazyflie_thrust_coefficient_matches_rotorpy_note_and_hover_speed():
    p = vehicle_params("crazyflie").plant
    # RotorPy: "k_thrust is inferred from 14.5 g thrust at 2500 rad/s" (per rotor)
    assert p.b * 2500.0**2 / 9.81 == pytest.approx(0.0145, rel=0.015)
    # hover: 4 b w^2 = m g at 1788.6 rad/s, under w_max with thrust-to-weight 1.95
    hover = math.sqrt(0.03 * 9.81 / (4 * 2.3e-8))
    assert hover == pytest.approx(1788.55, abs=0.01) and hover < p.w_max
    assert 4 * p.b * p.w_max**2 / (p.m * p.g) == pytest.approx(1.954, abs=1e-3)


def test_the_preset_mixes_as_the_x_frame_and_its_plus_equivalent_asks_the_same_of_a_rotor():
    """A pure roll or pitch torque tau: the X frame (rotors at d(+-1/sqrt2, +-1/sqrt2))
    changes every rotor by tau/(2 sqrt(2) d) (least-norm allocation), which is what the
    preset's mixer does; a "+" mixer with l = sqrt(2) d changes two rotors by the same
    amount."""
    import dataclasses

    from jaxquad.physics.mixer import forces_from_inputs
    from jaxquad.physics.state import Channels

    d = CRAZYFLIE["d"]
    pos = d / math.sqrt(2) * np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]])
    # rows: thrust, roll (sum y F), pitch (-sum x F), yaw (alternating)
    alloc = np.array([np.ones(4), pos[:, 1], -pos[:, 0], [1, -1, 1, -1]])
    model = vehicle_params("crazyflie").model
    plus = dataclasses.replace(model, frame=0.0, l=math.sqrt(2) * d)
    tau = 1e-4
    for axis in (1, 2):
        x_frame = np.linalg.lstsq(alloc, tau * np.eye(4)[axis], rcond=None)[0]
        u = Channels(0.0, tau if axis == 1 else 0.0, tau if axis == 2 else 0.0, 0.0)
        ours = np.array([float(f) for f in forces_from_inputs(u, model)])
        np.testing.assert_allclose(ours, x_frame, rtol=1e-12, atol=1e-18)
        plus_f = np.array([float(f) for f in forces_from_inputs(u, plus)])
        assert np.max(np.abs(plus_f)) == pytest.approx(np.max(np.abs(x_frame)), rel=1e-12)
        assert np.count_nonzero(np.abs(plus_f) > 1e-12) == 2


def test_paper_is_the_default_tree_leaf_for_leaf_and_lists_what_it_is():
    assert_trees_equal(vehicle_params("paper"), Params())
    assert vehicle_params() == Params()
    assert "Table II" in VEHICLES["paper"].source


def test_vehicles_json_lists_every_preset_with_its_source_and_every_plant_leaf(capsys):
    import dataclasses

    from jaxquad.physics.vehicle import Plant

    assert main(["vehicles", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)  # strict: no NaN or Infinity tokens
    assert [o["name"] for o in out] == list(VEHICLES) and len(out) >= 3
    leaves = [f.name for f in dataclasses.fields(Plant)]
    for o in out:
        assert o["source"] and list(o["plant"]) == leaves and {"m", "b", "g"} <= set(o["model"])
        assert all(isinstance(v, float) or v == "inf" for v in o["plant"].values())
        assert o["hover_w"] == pytest.approx(
            math.sqrt(o["plant"]["m"] * o["plant"]["g"] / (4 * o["plant"]["b"]))
        )
    by_name = {o["name"]: o for o in out}
    assert by_name["paper"]["plant"]["w_max"] == "inf"
    assert by_name["crazyflie"]["gains"]["phi"]["lambda"] == 15.0
    # RotorPy's coefficients (typed again here from hummingbird_params.py), zero for paper
    assert set(by_name["paper"]["aero"].values()) == {0.0}
    hb = by_name["hummingbird"]["aero"]
    assert (hb["c_Dx"], hb["c_Dz"], hb["k_d"], hb["k_z"], hb["k_flap"]) == (
        0.5e-2,
        1e-2,
        1.19e-4,
        2.32e-4,
        0.0,
    )
    assert main(["vehicles"]) == 0
    table = capsys.readouterr().out
    assert all(name in table for name in VEHICLES) and "RotorPy" in table


def test_an_unknown_vehicle_is_refused_naming_the_field_and_the_allowed_names(capsys):
    from jaxquad.sim.batch import simulate
    from jaxquad.spec.sweep import parse_spec

    assert main(["simulate", "--vehicle", "cf2"]) == 2
    err = capsys.readouterr().err
    assert "--vehicle: unknown vehicle 'cf2'; allowed: paper, crazyflie, hummingbird" in err
    assert main(["keys", "--vehicle", "cf2"]) == 2
    with pytest.raises(ConfigError, match=r"s\.toml: vehicle: unknown value 'cf2'; allowed: paper"):
        parse_spec({"vehicle": "cf2", "grid": {"plant.m": [0.4, 0.5]}}, "s.toml")
    with pytest.raises(ConfigError) as exc:
        simulate(vehicle="cf2")
    assert exc.value.field == "vehicle" and "allowed: paper, crazyflie" in str(exc.value)
    with pytest.raises(ConfigError, match="give params or vehicle, not both"):
        simulate(Params(), vehicle="crazyflie")


def test_user_keys_apply_after_the_preset_on_the_cli_and_in_specs():
    from jaxquad.cli import build_parser
    from jaxquad.cli.simulate import params_from_args, settings_from_args
    from jaxquad.spec.sweep import parse_spec

    args = build_parser().parse_args(
        ["simulate", "--vehicle", "crazyflie", "--set", "plant.m=0.04", "--set", "model.b=3e-8"]
    )
    params, overrides, _ = params_from_args(args, settings_from_args(args))
    assert (params.plant.m, params.model.m) == (0.04, 0.03)
    assert (params.plant.b, params.model.b) == (2.3e-8, 3e-8)
    assert params.plant.tau_motor == 0.072 and list(overrides) == ["plant.m", "model.b"]

    raw = {
        "vehicle": "crazyflie",
        "fixed": {"plant.w_max": 2400.0},
        "grid": {"gains.z.lambda": [40.0, 60.0]},
        "montecarlo": {
            "samples": 2,
            "fields": {"plant.m": {"dist": "uniform", "low": 0.9, "high": 1.1, "relative": True}},
        },
    }
    spec = parse_spec(raw, "s.toml")
    assert spec.vehicle == "crazyflie" and spec.base.plant.w_max == 2400.0
    assert spec.base.model.m == spec.base.plant.m == 0.03  # the relative field's nominal
    assert spec.base.gains.z.kp == pytest.approx(64.3, abs=0.05)  # the preset's pid gains
    paper = parse_spec({k: v for k, v in raw.items() if k != "vehicle"}, "s.toml")
    assert paper.vehicle == "paper" and paper.base.plant.m == 0.5
    assert paper.digest() != spec.digest()


def test_the_vehicle_is_recorded_off_the_default_only(capsys):
    from jaxquad.reports.sweep import _run_lines
    from jaxquad.spec.sweep import parse_spec
    from jaxquad.store.provenance import provenance

    raw = {"grid": {"gains.z.lambda": [40.0, 60.0]}}
    for vehicle, shown in (("paper", False), ("crazyflie", True)):
        spec = parse_spec({**raw, "vehicle": vehicle}, "s.toml")
        text = "\n".join(_run_lines(spec, 2, None, None, 1, None))
        assert ("vehicle `crazyflie`" in text) is shown
        assert ("the `crazyflie` preset" in text) is shown  # the base gains' origin
        assert ("vehicle" in provenance(spec)) is shown
    assert main(["keys", "plant.tau_motor", "--vehicle", "crazyflie", "--csv"]) == 0
    assert "plant.tau_motor,0.072," in capsys.readouterr().out


def test_a_crazyflie_holds_its_point_at_the_hover_rotor_speed_and_feels_the_wind():
    """Issue 30's cases, as two batches of the preset (its own RotorPy aerodynamics on):
    under ``hold`` in still air the flight converges and its rotors end at
    sqrt(m g / (4 b)) within 1 %, and a 3 m/s mean wind moves its x indices; under the
    attitude reference the same wind moves phi and theta (through rotor drag), where the
    paper's drag-only model leaves them untouched."""
    from jaxquad.sim.batch import simulate_batch
    from jaxquad.sim.convergence import judge
    from jaxquad.sim.settings import Settings

    wind = {"wind.mean.x": np.array([0.0, 3.0])}
    held = simulate_batch(wind, vehicle="crazyflie", settings=Settings(reference="hold", T=3.0))
    calm = judge(held.columns(), 0.05, 0.5)
    assert not np.asarray(held.diverged).any() and bool(calm["converged"][0])
    hover = math.sqrt(0.03 * 9.81 / (4 * 2.3e-8))
    for w in held.final_rotors:
        assert np.asarray(w)[0] == pytest.approx(hover, rel=0.01)
    assert np.asarray(held.peak_rpm).max() * 2 * math.pi / 60 <= 2500.0 * (1 + 1e-6)  # w_max
    x_ise = np.asarray(held.position_metrics[0].ISE)
    assert x_ise[1] > 1e3 * max(x_ise[0], 1e-12)
    att = simulate_batch(wind, vehicle="crazyflie", settings=Settings(T=1.0))
    for ch in ("phi", "theta"):
        ise = np.asarray(getattr(att.metrics, ch).ISE)
        assert ise[1] != ise[0], ch


def test_a_comparisons_tunings_fly_the_populations_vehicle(tmp_path):
    import shutil

    from jaxquad.physics.param_keys import get
    from jaxquad.spec.values import read_toml
    from jaxquad.studies.compare import parse_compare_spec, tuning_spec

    root = Path(__file__).resolve().parents[1] / "sweeps"
    shutil.copy(root / "compare_tune.toml", tmp_path)
    raw = read_toml(str(root / "compare_controllers.toml"))
    raw = {**raw, "vehicle": "crazyflie"}
    raw["compare"] = {**raw["compare"], "controllers": ["st-equivalent"], "table_one": []}
    path = str(tmp_path / "c.toml")
    tuned = tuning_spec(parse_compare_spec(raw, path), "st-equivalent").sweep
    assert tuned.vehicle == "crazyflie" and float(get(tuned.base, "model.m")) == 0.03
    # the tuning spec says how to tune, never on which vehicle
    tune = tmp_path / "compare_tune.toml"
    tune.write_text('vehicle = "crazyflie"\n' + tune.read_text())
    with pytest.raises(ConfigError, match="compare_tune.toml: vehicle: set by the comparison's"):
        parse_compare_spec(raw, path)


def test_a_specs_identity_holds_its_non_default_leaves_only():
    """The digest hashes the leaves that differ from the defaults: the paper's tree has none,
    a preset's every leaf it sets, so another vehicle is another spec, while a leaf added to
    the tree at a neutral default changes no existing identity."""
    from jaxquad.physics.param_keys import changed_leaves, with_values
    from jaxquad.physics.params import Params
    from jaxquad.physics.presets import vehicle_params
    from jaxquad.spec.sweep import parse_spec

    assert changed_leaves(Params()) == []
    assert changed_leaves(with_values(Params(), {"plant.m": 0.6})) == [("plant.m", 0.6)]
    cf = dict(changed_leaves(vehicle_params("crazyflie")))
    assert cf["plant.m"] == cf["model.m"] == 0.03 and cf["aero.k_d"] == 10.2506e-7
    raw = {"grid": {"plant.m": [0.4, 0.5]}}
    paper, crazy = parse_spec(raw), parse_spec({**raw, "vehicle": "crazyflie"})
    assert paper.digest() != crazy.digest() == parse_spec({**raw, "vehicle": "crazyflie"}).digest()
