"""``jaxquad simulate``'s text verdict names what failed, and what nearly did: a flight
that did not converge names each channel at or above the tolerance with its final error; a
converged position flight gives its worst final position error against its tolerance; the
table carries x and y's final errors. On hand-made outputs whose answer is known."""

from jaxquad.cli.simulate_output import format_table
from jaxquad.metrics.indices import INDEX_NAMES
from jaxquad.physics.state import CHANNELS
from jaxquad.sim.settings import Settings


def _out(final_error, converged, position_error=None):
    out = {
        "metrics": {ch: {n: 0.0 for n in INDEX_NAMES} for ch in CHANNELS},
        "final_error": dict(zip(CHANNELS, final_error)),
        "diverged": False,
        "lost": None,
        "converged": converged,
        "tolerance": 0.05,
        "peak_rpm": 5000.0,
        "settings": {"position_tolerance": 0.5},
    }
    if position_error is not None:
        out["position_error"] = dict(zip("xyz", position_error))
        out["position_metrics"] = {ax: {n: 0.0 for n in INDEX_NAMES} for ax in "xy"}
    return out


def test_a_flight_that_did_not_converge_names_the_channel_and_its_final_error():
    text = format_table(_out([0.0, 0.01, 1.08, 0.0], False), Settings())
    assert "did NOT CONVERGE: theta final error 1.08 (tolerance 0.05)" in text
    both = format_table(_out([0.2, 0.01, -1.08, 0.0], False), Settings())
    assert "NOT CONVERGE: z final error 0.2, theta final error -1.08 (tolerance 0.05)" in both


def test_a_converged_position_flight_gives_its_worst_position_error_and_x_y_finals():
    settings = Settings(reference="helix")
    text = format_table(_out([0.0] * 4, True, [-0.40, 0.08, 0.01]), settings)
    assert "worst final position error 0.4 m in x (tolerance 0.5 m)" in text
    rows = {line.split()[0]: line.split() for line in text.splitlines() if line[:2] in ("x ", "y ")}
    assert rows["x"][-1] == "-0.4" and rows["y"][-1] == "0.08"
    closer = format_table(_out([0.0] * 4, True, [0.01, -0.30, 0.0]), settings)
    assert "worst final position error 0.3 m in y" in closer
    angle = format_table(_out([0.0] * 4, True), Settings())
    assert angle.endswith("converged (every final error below 0.05)")


def test_the_json_settings_are_the_ones_that_flew(capsys):
    import json

    from jaxquad.cli import main

    args = ["simulate", "--vehicle", "crazyflie", "--reference", "hold", "--T", "0.1", "--json"]
    main([*args, "--set", "wind.mean.x=6", "--set", "sensor.latency=20"])
    out = json.loads(capsys.readouterr().out)
    settings = out["settings"]
    assert settings["wind"] and settings["sensing"] and settings["latency_buffer"] == 20
    assert (out["seed"], out["variant"]) == (0, 0)
    main(args)
    plain = json.loads(capsys.readouterr().out)["settings"]
    assert not plain["wind"] and not plain["sensing"] and plain["latency_buffer"] == 0
