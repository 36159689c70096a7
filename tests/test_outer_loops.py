"""The outer loops pd, pid and st (jaxquad.references.outer_loop) in a constant wind, against
the closed form of their steady states: PD stops at the offset e = -delta/kp (delta = k1 W/m,
the wind's drag per mass on the vehicle at rest), the integral loops at e = 0 (and PID, its
integral term bounded by i_max, at e = -(delta - i_max)/kp); at rest every loop leans so that
the thrust's horizontal part cancels the drag, g tan(theta) = delta. Then the anti-windup rule,
and the outer loop as a setting, a spec key, a grid axis and a tuned channel."""

import numpy as np
import pytest

from jaxquad import Params, Settings
from jaxquad.errors import ConfigError
from jaxquad.references import outer_loop
from jaxquad.references.registry import check_reference_keys
from jaxquad.sim.batch import simulate_batch
from jaxquad.spec.sweep import parse_spec
from jaxquad.spec.tune import parse_tune_spec

W, T = 3.0, 14.0
P = Params()
#: The wind's drag per mass on the paper vehicle at rest [m/s^2] (eq 2.15 on the airspeed).
DELTA = P.plant.k1 * W / P.plant.m
#: The flights of one compiled shape per loop: still air, the wind, the wind with the
#: integral term bounded below delta (pid: the rest is an offset).
FLIGHTS = {"wind.mean.x": np.array([0.0, W, W]), "outer.i_max": np.array([5.0, 5.0, 0.5])}


@pytest.fixture(scope="module", params=["pd", "pid", "st"])
def flown(request):
    loop = request.param
    settings = Settings(reference="hold", outer=loop, T=T, x64=True)
    return loop, simulate_batch(FLIGHTS, settings=settings)


def test_every_loop_stops_where_its_closed_form_says(flown):
    loop, r = flown
    ex = np.asarray(r.position_error.x)  # p_ref - p at T
    ey = np.asarray(r.position_error.y)
    assert not np.asarray(r.diverged).any()
    # still air: on its point; st within its residual oscillation (the inner loops' lag is
    # a dynamic the position super-twisting loop does not model: it chatters by mm)
    near = 1e-4 if loop != "st" else 1e-2
    assert abs(ex[0]) < near and np.all(np.abs(ey) < near)
    if loop == "pd":
        # the offset of the PD loop: kp e + delta = 0, whatever the integral's bound
        assert ex[1] == pytest.approx(-DELTA / P.outer.kp_xy, rel=1e-4)
        assert ex[2] == pytest.approx(-DELTA / P.outer.kp_xy, rel=1e-4)
    else:  # the integral removes it
        assert abs(ex[1]) < (1e-3 if loop == "pid" else 2e-2) * DELTA / P.outer.kp_xy
    if loop == "pid":
        # the integral term saturated at i_max = 0.5 < delta leaves the rest to kp
        assert ex[2] == pytest.approx(-(DELTA - 0.5) / P.outer.kp_xy, rel=1e-4)
    # at rest in the wind the thrust's horizontal part cancels the drag: with the vertical
    # balance cphi cth T = g, the x part of eq 2.17 is -delta and the y part 0 (st never
    # comes to rest: its commanded acceleration chatters by ~0.3 m/s^2 about -delta)
    if loop == "st":
        return
    s = r.final_state
    phi, theta, psi = (np.asarray(v)[1:] for v in (s.phi, s.theta, s.psi))
    ax, ay, _ = outer_loop.forward(phi, theta, psi, P.plant.g / (np.cos(phi) * np.cos(theta)), 0)
    assert np.asarray(ax) == pytest.approx([-DELTA, -DELTA], rel=1e-4)
    assert np.all(np.abs(np.asarray(ay)) < 1e-4 * DELTA)


def test_the_integrand_is_held_while_a_limit_is_active_and_the_integral_clamped():
    o = P.outer
    rates = (np.array([0.3, 0.3]), np.array([-0.3, -0.3]))
    held = outer_loop.held_integrands(rates, np.array([False, True]))
    assert [np.asarray(h).tolist() for h in held] == [[0.3, 0.0], [-0.3, 0.0]]
    # the clamp i_max / ki: at its bound the integral stops while pushed out and moves
    # back at once when the integrand turns; the term ki I never exceeds i_max
    bound = outer_loop.integral_bound("pid", o)
    assert bound == pytest.approx(o.i_max / o.ki_xy)
    assert outer_loop.integral_bound("st", o) == pytest.approx(o.i_max / o.alpha_xy)
    assert outer_loop.integral_bound("pd", o) is None
    z = outer_loop.OuterState(0.0, 0.0, 0.0, 0.0, bound, -bound)
    out = outer_loop.euler_step(z, 0.0, 0.0, (1.0, -1.0), 0.01, bound)
    assert (float(out.ix), float(out.iy)) == (bound, -bound)
    back = outer_loop.euler_step(z, 0.0, 0.0, (-1.0, 1.0), 0.01, bound)
    assert float(back.ix) == pytest.approx(bound - 0.01) and float(back.iy) == pytest.approx(
        0.01 - bound
    )


def test_the_thrust_limit_is_what_the_rotors_give_and_never_without_a_limit():
    model, plant = P.model, P.plant
    assert not bool(outer_loop.thrust_limited(1e6, 0.0, 0.0, model, plant))  # w_max = inf
    w_max = 400.0
    limited_plant = plant.__class__(**{**plant.__dict__, "w_max": w_max})
    most = 4 * model.b * w_max**2 / model.m  # thrust per mass the rotors give
    # a horizontal command of 0.6 of it: the vertical part that makes the whole the most
    ax = 0.6 * most
    az = np.sqrt(most**2 - ax**2) - model.g
    assert bool(outer_loop.thrust_limited(ax * 1.001, 0.0, az, model, limited_plant))
    assert not bool(outer_loop.thrust_limited(ax * 0.999, 0.0, az, model, limited_plant))


def test_an_outer_gain_no_flown_loop_reads_is_refused_naming_the_key():
    hold = Settings(reference="hold", outer="pd")
    with pytest.raises(ConfigError, match=r"outer.ki_xy.*not read by the outer loop 'pd'"):
        check_reference_keys(["outer.ki_xy"], hold)
    check_reference_keys(["outer.kp_xy", "outer.tilt_max"], hold)
    check_reference_keys(["outer.ki_xy"], hold, ["pd", "pid"])  # a settings.outer axis
    with pytest.raises(ConfigError, match="settings.outer.*allowed: pd, pid, st"):
        Settings(reference="hold", outer="pi")


def test_the_outer_loop_is_a_spec_key_and_a_grid_axis_of_position_references_only():
    base = {"reference": "hold", "T": 1.0}
    spec = parse_spec({**base, "outer": "st", "grid": {"outer.lambda_xy": [1.0, 2.0]}}, "s.toml")
    assert spec.settings.outer == "st"
    spec = parse_spec(
        {**base, "grid": {"settings.outer": ["pd", "st"], "plant.m": [0.5]}}, "s.toml"
    )
    assert spec.varied_static == ["settings.outer"]
    assert [spec.settings_for({"settings.outer": v}).outer for v in ("pd", "st")] == ["pd", "st"]
    with pytest.raises(ConfigError, match=r"s.toml: outer: not read by reference 'attitude'"):
        parse_spec({"outer": "pid", "grid": {"plant.m": [0.5]}}, "s.toml")
    with pytest.raises(ConfigError, match=r"\[grid\] outer.alpha_xy.*not read by the outer"):
        parse_spec({**base, "outer": "pid", "grid": {"outer.alpha_xy": [1.0]}}, "s.toml")


def test_the_x_and_y_channels_tune_the_outer_loop_gains():
    raw = {
        "reference": "hold",
        "T": 1.0,
        "tune": {"channels": ["z", "x", "y"]},
        "objective": {"x": {"ITAE": 1.0}},
        "montecarlo": {
            "samples": 2,
            "fields": {"plant.m": {"dist": "uniform", "low": 0.4, "high": 0.6}},
        },
    }
    spec = parse_tune_spec(raw, "t.toml")
    assert spec.keys == [
        "gains.z.lam",
        "gains.z.alpha",
        "outer.kp_xy",
        "outer.kd_xy",
        "outer.ki_xy",
    ]
    spec = parse_tune_spec({**raw, "outer": "st"}, "t.toml")
    assert spec.keys[2:] == ["outer.lambda_xy", "outer.alpha_xy"]
    bad = {**raw, "tune": {"channels": ["x"], "outer_gains": ["lambda"]}}
    with pytest.raises(
        ConfigError, match=r"\[tune\] outer_gains.*not read by the outer loop 'pid'"
    ):
        parse_tune_spec(bad, "t.toml")
    angles = {**raw, "reference": "attitude", "objective": {"z": {"ITAE": 1.0}}}
    with pytest.raises(ConfigError, match=r"\[tune\] channels.*position references"):
        parse_tune_spec(angles, "t.toml")


def test_the_st_loop_condition_bounds_the_wind_drag_rate_by_hand():
    from jaxquad.physics.param_keys import with_values
    from jaxquad.stability.outer import outer_condition

    # a 2 m/s 1-cosine gust over 0.5 s on a 3 m/s mean: |dw/dt| <= pi 2 / 0.5
    p = with_values(
        P,
        {
            "wind.mean.x": 3.0,
            "wind.gust.x.amp": 2.0,
            "wind.gust.x.duration": 0.5,
            "outer.lambda_xy": 50.0,
            "outer.alpha_xy": 15.0,
        },
    )
    out = outer_condition(p, q=0.5)
    drag = P.plant.k1 / P.plant.m
    C = drag * np.pi * 2.0 / 0.5  # model = plant: no mismatch term
    assert out["C"] == pytest.approx(C, rel=1e-12) and out["max_h"] == pytest.approx(drag * 5.0)
    # SPEC 10 with k = 1: lambda_min = sqrt(2 / (alpha - C)) (alpha + C) (1 + q) / (1 - q)
    lam_min = np.sqrt(2.0 / (15.0 - C)) * (15.0 + C) * 1.5 / 0.5
    assert out["lambda_min"] == pytest.approx(lam_min, rel=1e-12) and out["holds"]
    assert not outer_condition(with_values(p, {"outer.alpha_xy": 0.9 * C}))["holds"]
    turbulent = outer_condition(with_values(p, {"wind.turbulence.w20": 6.0}))
    assert not turbulent["holds"] and "turbulence" in turbulent["assumes"]


def test_the_readme_hold_in_wind_runs_as_written_and_pd_keeps_its_closed_form_offset(capsys):
    import json
    import os
    import re

    from jaxquad.cli import main

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    readme = open(os.path.join(root, "README.md")).read()
    line = re.search(
        r"\.venv/bin/jaxquad (simulate --vehicle crazyflie --reference hold[^\n]*)", readme
    )
    args = line.group(1).split()
    assert main([*args, "--json"]) == 0  # converged
    out = json.loads(capsys.readouterr().out)
    assert out["settings"]["outer"] == "pid" and abs(out["position_error"]["x"]) < 0.01
    assert main([*args, "--outer", "pd", "--json"]) == 0
    e = json.loads(capsys.readouterr().out)["position_error"]["x"]
    assert abs(e) > 10 * abs(out["position_error"]["x"])
    # the same flight from Python: PD at rest, kp e is the horizontal acceleration the thrust
    # gives (eq 2.17 with the vertical balance cphi cth T = g, at the held heading)
    from jaxquad.physics.param_keys import with_values
    from jaxquad.physics.presets import vehicle_params
    from jaxquad.sim.batch import simulate

    params = with_values(vehicle_params("crazyflie"), {"wind.mean.x": 3.0})
    r = simulate(params, Settings(reference="hold", outer="pd", T=8.0))
    assert float(r.position_error.x) == pytest.approx(e, rel=1e-6)
    f = r.final_state
    g = float(params.model.g)
    ax, _, _ = outer_loop.forward(f.phi, f.theta, f.psi, g / (np.cos(f.phi) * np.cos(f.theta)), 0)
    assert params.outer.kp_xy * e == pytest.approx(float(ax), rel=2e-2)


def test_a_replay_line_flies_the_outer_loop_of_its_run(capsys):
    import json

    from jaxquad.cli import main
    from jaxquad.physics.presets import vehicle_params
    from jaxquad.reports.simulate_line import simulate_line
    from jaxquad.sim.features import with_features

    params = vehicle_params("crazyflie")  # a finite w_max: with_features sets rotor_limit
    settings = with_features(params, Settings(reference="hold", outer="st", T=0.5))
    assert settings.rotor_limit
    line = simulate_line(settings, params, "crazyflie")
    assert "--outer st" in line.split(" --set")[0]
    assert "--outer" not in simulate_line(
        with_features(params, Settings(reference="hold")), params, "crazyflie"
    )
    assert main([*line.split()[1:], "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["settings"]["outer"] == "st"
