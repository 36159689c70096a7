"""Position references, the outer loop and the helices (issue 3)."""

import jax.numpy as jnp
import numpy as np
import pytest

from jaxquad.physics.param_keys import with_values
from jaxquad.physics.params import Params
from jaxquad.references.outer_loop import forward, inversion
from jaxquad.references.paths import with_derivatives
from jaxquad.sim.batch import simulate, simulate_batch
from jaxquad.sim.settings import Settings

BOUND = 0.15  # [m]: stated bound on |p_ref - p| after the 3 s transient (measured 0.085)


HELIX = {
    kind: Settings(reference=kind, T=8.0, x64=True, record_every=5)
    for kind in ("helix", "oblique-helix", "oblique-helix-v")
}


@pytest.mark.parametrize("kind", list(HELIX))
def test_helices_are_tracked_within_the_stated_bound_after_the_transient(kind):
    r = simulate(Params(), HELIX[kind])
    tr = r.trajectory
    t = np.asarray(tr.t)
    err = np.sqrt(
        sum((np.asarray(a) - np.asarray(b)) ** 2 for a, b in zip(tr.path, (tr.s.x, tr.s.y, tr.s.z)))
    )
    assert not bool(r.diverged) and not bool(r.tilt_limited)
    assert err[t > 3.0].max() < BOUND, err[t > 3.0].max()


def test_inversion_round_trip_returns_the_commanded_acceleration():
    rng = np.random.default_rng(0)
    for _ in range(20):
        ax, ay, az = rng.uniform(-4, 4, 3)
        psi = rng.uniform(-np.pi, np.pi)
        phi, theta, thrust = inversion(ax, ay, az, psi, 9.81)
        got = forward(phi, theta, psi, thrust, 9.81)
        np.testing.assert_allclose(got, (ax, ay, az), rtol=1e-12, atol=1e-12)


def test_path_derivatives_come_from_autodiff():
    p, dp, ddp = with_derivatives("helix", jnp.asarray(0.7), Params().ref)
    np.testing.assert_allclose(
        [dp.x, dp.y, dp.z], [4 * np.cos(0.7), -5 * np.sin(0.7), 1.0], rtol=1e-12
    )
    np.testing.assert_allclose([ddp.x, ddp.y], [-4 * np.sin(0.7), -5 * np.cos(0.7)], rtol=1e-12)
    ref = Params().ref
    for i, wp in enumerate((ref.wp0, ref.wp1, ref.wp2, ref.wp3)):
        p, dp, _ = with_derivatives("waypoints", jnp.asarray(i * ref.leg_T), ref)
        np.testing.assert_allclose(list(p), list(wp), atol=1e-12)  # passes every waypoint
        np.testing.assert_allclose(list(dp), [0, 0, 0], atol=1e-12)  # at rest there


def test_a_path_that_needs_more_tilt_than_allowed_is_flagged():
    # the settings of the helix test above: its compiled program flies this one too
    steep = simulate(with_values(Params(), {"outer.tilt_max": 0.1}), HELIX["helix"])
    assert bool(steep.tilt_limited) and float(steep.tilt_limited_time) > 1.0
    easy = simulate(Params(), Settings(reference="waypoints", T=3.0, x64=True))
    assert not bool(easy.tilt_limited) and float(easy.tilt_limited_time) == 0.0


def test_mass_sweep_on_the_helix_runs_in_one_batch():
    m = np.linspace(0.4, 0.6, 8)
    r = simulate_batch({"plant.m": m}, settings=Settings(reference="helix", T=3.0, x64=True))
    assert r.position_metrics[0].IAE.shape == (8,)
    assert not np.asarray(r.diverged).any()
    assert np.all(np.isfinite(np.asarray(r.position_metrics[1].ISE)))


def test_literal_angle_reference_helix_leaves_the_angle_bounds_and_is_flagged():
    r = simulate(Params(), Settings(reference="helix-literal", T=3.0, x64=True))
    assert bool(r.diverged) and int(r.reason) == 2 and float(r.t_diverged) < 1.0


def test_start_at_rest_and_json_has_position_metrics(capsys):
    import json

    from jaxquad.cli import main

    args = ["--reference", "waypoints", "--start", "rest", "--T", "1", "--tolerance", "0.1"]
    assert main(["simulate", *args, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["position_metrics"]) == {"x", "y"} and "tilt_limited" in out


def test_yaw_along_the_path_follows_the_heading():
    r = simulate(
        Params(), Settings(reference="waypoints", yaw="path", T=2.0, x64=True, record_every=10)
    )
    tr = r.trajectory
    t = np.asarray(tr.t)
    i = np.argmin(np.abs(t - 1.5))  # mid first leg: heading along +x
    assert abs(float(tr.r.psi[i])) < 1e-6 and abs(float(tr.s.psi[i])) < 0.05


def test_tuning_objective_accepts_position_indices():
    from jaxquad.spec.tune import parse_tune_spec

    spec = parse_tune_spec(
        {
            "reference": "helix",
            "T": 0.2,
            "tune": {"channels": ["phi"]},
            "objective": {"x": {"IAE": 1.0}, "phi": {"ITAE": 1.0}},
            "montecarlo": {
                "samples": 2,
                "fields": {
                    "plant.m": {"dist": "uniform", "low": 0.9, "high": 1.1, "relative": True}
                },
            },
        }
    )
    from jaxquad.tuning.objective import draw_plants, evaluate, initial_log_gains

    v = evaluate(spec, np.exp(initial_log_gains(spec))[None], draw_plants(spec, 2, 0))
    assert np.isfinite(v).all() and v[0] > 0


def test_stability_columns_work_on_position_references():
    # the inner references come from the command filter; their derivatives along the flow
    # enter dh through forward-mode AD of the outer loop
    r = simulate(Params(), Settings(reference="helix", T=2.0, x64=True, stability=True))
    cols = r.stability_columns(Params().gains)
    assert cols["z.C"] < 1e-6  # exact model: h_eff of z vanishes
    assert np.isfinite(cols["phi.C"]) and cols["phi.C"] > 0
    assert set(cols) >= {"phi.cond_holds", "phi.lambda_margin", "psi.alpha_margin"}


def test_path_yaw_never_jumps_by_two_pi_on_the_helix():
    r = simulate(
        Params(), Settings(reference="helix", yaw="path", T=10.0, x64=True, record_every=10)
    )
    psi_ref = np.asarray(r.trajectory.r.psi)
    assert np.max(np.abs(np.diff(psi_ref))) < 0.5  # 10 ms apart: no 2 pi wrap
    assert float(r.metrics.psi.ISE) < 0.05 and not bool(r.diverged)


def test_a_sweep_on_a_position_reference_reports_position_error_failures(tmp_path):
    from jaxquad.runs.sweep import run_sweep
    from jaxquad.spec.sweep import parse_spec

    spec = parse_spec(
        {"reference": "helix", "T": 10.0, "chunk": 2, "grid": {"plant.w_max": [50.0, 1e4]}},
        str(tmp_path / "s.toml"),
    )
    df = run_sweep(spec, out=str(tmp_path / "o"), devices=1, progress=False, report=False)
    assert list(df["reason"]) == ["position-error", "none"]


def test_the_reference_leaves_table_is_what_each_reference_reads():
    """REFERENCE_LEAVES against the references themselves: a ref.* leaf is listed for a
    reference exactly when changing it changes the reference's output (its path and, for
    hold, its own heading)."""
    import dataclasses

    import jax

    from jaxquad.references import angles, paths
    from jaxquad.references.registry import REFERENCE_LEAVES

    base = Params().ref
    times = [np.float64(t) for t in (0.4, 1.3, 4.1, 7.7)]  # every leg of the waypoints
    tables = {**angles.REFERENCES, **paths.POSITION_REFERENCES}
    for kind, heading in paths.HEADINGS.items():
        tables[kind] = lambda t, ref, p=tables[kind], h=heading: (*p(t, ref), h(t, ref))
    for kind, fn in tables.items():
        reads = set()
        for f in dataclasses.fields(base):
            value = getattr(base, f.name)
            bumped = jax.tree.map(lambda v: v + 0.37, value)
            moved = dataclasses.replace(base, **{f.name: bumped})
            for t in times:
                if any(not np.allclose(x, y) for x, y in zip(fn(t, base), fn(t, moved))):
                    reads.add(f.name)
        assert reads == set(REFERENCE_LEAVES.get(kind, ())), kind
