"""The realism report's sentences are computed: each is fed hand-made tables that should
flip it (what sets the boundary, how the mean wind moves it, what the aerodynamics change,
the calm cell, gust rejection, rotor faults, payload) and its text follows the table."""

import numpy as np
import pandas as pd

from jaxquad.reports import realism_text as rt
from jaxquad.reports.realism_gust import gust_lines
from jaxquad.studies.realism_tables import BOUNDARY, INTERVAL_HI, INTERVAL_LO, LATENCY, MEAN, W20

CFG = {"vehicle": "crazyflie", "aero": True, "reference": "hold", "controller": "pid"}


def _effects(mean, w20, latency, **cfg):
    """The main-effects rows of one configuration with these effects (lowest share 0)."""
    rows = []
    for factor, effect, top in ((MEAN, mean, 9.0), (W20, w20, 12.0), (LATENCY, latency, 40.0)):
        rows.append(
            {
                **{**CFG, **cfg},
                "factor": factor,
                "effect": effect,
                "lowest": 0.0,
                "lowest at": 0.0,
                "highest": effect,
                "highest at": top,
            }
        )
    return pd.DataFrame(rows)


def _plants(rule, n=40, **cfg):
    """One configuration's flights over two mean winds, one w20, two latencies and ``n``
    plants, each not converged where ``rule(mean wind, latency, plant)``."""
    rows = [
        (m, 0.0, lat, p, bool(rule(m, lat, p)))
        for m in (0.0, 9.0)
        for lat in (0, 40)
        for p in range(n)
    ]
    df = pd.DataFrame(rows, columns=[MEAN, W20, LATENCY, "sample", "not_converged"])
    return df.assign(**{**CFG, **cfg})


def _factor_text(flights):
    from jaxquad.studies.realism_paired import effects_paired, ranking

    effects = effects_paired(flights)
    return "\n".join(rt.factor_lines(effects, ranking(flights, effects)))


def test_what_sets_the_boundary_follows_the_paired_verdicts():
    # every plant fails at 40 samples and none at 0: latency's effect is 1, mean wind's 0
    text = _factor_text(_plants(lambda m, lat, p: lat == 40))
    assert "latency sets the boundary (its main effect distinguishably larger than the" in text
    assert (
        "for 1 of 1 configurations: crazyflie (aero), hold, pid (latency raises the share" in text
    )
    assert (
        "(1.00 at 40 samples against 0.00 at 0 samples; ratio inf (95 % CI inf-inf over 40" in text
    )
    assert "mean wind does not distinguishably change the share not converged" in text
    assert "latency's main effect against mean wind's: ratio inf" in text
    # the same plants fail wherever they fly: no factor distinguishably changes the share
    text = _factor_text(_plants(lambda m, lat, p: p % 2 == 0))
    assert "no factor distinguishably changes the share not converged for 1 of 1" in text
    assert "sets the boundary" not in text and "raises" not in text
    # half the plants feel the latency, the other half the mean wind: the two effects are
    # equal (0.5 each), each distinguishable from none, not from each other
    rule = lambda m, lat, p: (lat == 40 and p % 2 == 0) or (m == 9.0 and p % 2 == 1)  # noqa: E731
    text = _factor_text(_plants(rule))
    assert (
        "mean wind and latency are comparable (the larger main effect not distinguishable" in text
    )
    assert "latency raises the share not converged" in text
    assert "mean wind raises the share not converged" in text
    assert "sets the boundary" not in text
    # a weak latency effect on few plants is not distinguishable from resampling them
    text = _factor_text(_plants(lambda m, lat, p: lat == 40 and p == 0 or p == 1, n=8))
    assert "no factor distinguishably changes the share not converged" in text
    text = _factor_text(_plants(lambda m, lat, p: lat == 40 and p < 6 or p == 7, n=8))
    assert "latency sets the boundary" in text


def test_the_headline_gives_each_factors_smallest_and_largest_main_effect():
    both = pd.concat([_effects(0.1, 0.02, 0.9), _effects(0.8, 0.05, 0.3, controller="smc")])
    line = rt.headline_lines(both)[0]
    assert "over the 2 configurations, smallest to largest: mean wind 0.10" in line
    assert "to 0.80 (crazyflie (aero), hold, smc); turbulence (w20) 0.02" in line
    assert (
        "latency 0.30 (crazyflie (aero), hold, smc) to 0.90 (crazyflie (aero), hold, pid)." in line
    )


def _boundary(values, vehicle="crazyflie", aero=True, controller="pid", w20=0.0, interval=None):
    """Boundary rows over three mean winds; ``interval``: (lo, hi) per row, default none."""
    interval = interval or [(np.nan, np.nan)] * len(values)
    return pd.DataFrame(
        [
            {
                **CFG,
                "vehicle": vehicle,
                "aero": aero,
                "controller": controller,
                MEAN: m,
                W20: w20,
                BOUNDARY: b,
                INTERVAL_LO: lo,
                INTERVAL_HI: hi,
                "plants": 40,
            }
            for m, b, (lo, hi) in zip((0.0, 3.0, 9.0), values, interval)
        ]
    )


def test_the_mean_wind_lowers_raises_or_does_not_move_the_boundary_by_its_intervals():
    text = "\n".join(rt.wind_boundary_lines(_boundary([20.0, 10.0, 5.0])))
    assert "a mean wind of 9 m/s lowers the boundary for 1 of 1" in text
    assert "crazyflie (aero), hold, pid: 20 samples (no cell's interval contains 50 %) at 0" in text
    assert "(over the mean winds: 20 [-], 10 [-], 5 [-])" in text
    text = "\n".join(rt.wind_boundary_lines(_boundary([5.0, 10.0, np.nan])))
    assert "raises the boundary" in text and "none within the grid (no cell's" in text
    text = "\n".join(rt.wind_boundary_lines(_boundary([20.0, 5.0, 20.0])))
    assert "does not distinguishably move the boundary for 1 of 1" in text and "lowers" not in text
    # the same points, but the intervals overlap: not distinguishable
    wide = [(5.0, 20.0), (5.0, 10.0), (5.0, 10.0)]
    text = "\n".join(rt.wind_boundary_lines(_boundary([20.0, 10.0, 5.0], interval=wide)))
    assert "does not distinguishably move the boundary for 1 of 1" in text
    assert "20 samples (interval 5-20) at 0 m/s, 5 samples (interval 5-10) at 9 m/s" in text
    assert "(over the mean winds: 20 [5-20], 10 [5-10], 5 [5-10])" in text
    # only the smallest w20 is read
    both = pd.concat([_boundary([20.0, 20.0, 20.0]), _boundary([0.0, 0.0, 0.0], w20=6.0)])
    assert "does not distinguishably move" in "\n".join(rt.wind_boundary_lines(both))


def _gust(peak_off, peak_on, controller="pid"):
    rows = []
    for aero, peak in ((False, peak_off), (True, peak_on)):
        rows.append(
            {
                **CFG,
                "vehicle": "paper",
                "aero": aero,
                "controller": controller,
                "still air: peak deviation [m]": peak,
                "still air: recovery [s]": 1.5,
                "still air: not recovered": 0.0,
                "every wind: peak deviation [m]": peak,
                "every wind: recovery [s]": 2.0,
                "every wind: not recovered": 0.25 if aero else 0.5,
            }
        )
    return pd.DataFrame(rows)


def _aero_flights(rule_off, rule_on, peak_off=0.2, peak_on=0.3, n=40):
    """paper, hold, pid without and with aerodynamics on the same ``n`` plants."""
    frames = []
    for aero, rule, peak in ((False, rule_off, peak_off), (True, rule_on, peak_on)):
        df = _plants(rule, n=n, vehicle="paper", aero=aero)
        df[W20] = 0.0
        frames.append(df.assign(**{"pos.peak_deviation": peak + 0.01 * df["sample"]}))
    return pd.concat(frames, ignore_index=True)


def _aero_text(flights, boundary):
    from jaxquad.studies.realism_paired import aero_paired

    return "\n".join(rt.aero_lines(boundary, aero_paired(flights)))


def test_the_aerodynamics_lines_follow_the_paired_verdicts_and_the_boundaries_intervals():
    off = _boundary([20.0, 20.0, 10.0], vehicle="paper", aero=False)
    on = _boundary([10.0, 20.0, np.nan], vehicle="paper", aero=True)
    bounds = pd.concat([off, on])
    # with them every plant fails also at latency 0: distinguishably higher
    worse = _aero_flights(lambda m, lat, p: lat == 40, lambda m, lat, p: True)
    text = _aero_text(worse, bounds)
    assert "Over 1 configurations of `paper` flown with and without aerodynamics on the" in text
    assert (
        "share not converged over the grid is 0 lower with them, 1 higher with them, 0 not" in text
    )
    assert "the boundary with them is lower in 1, higher in 1 and not distinguishable" in text
    assert (
        "paper, hold, pid: the share not converged over the grid is higher with them (1.00" in text
    )
    assert "with, 0.50 without; ratio 2 (95 % CI 2-2 over 40 plants): worse)" in text
    assert "the median peak deviation after the gust in still air is higher with them" in text
    # the same flights with and without: not distinguishable, and the peaks equal
    same = _aero_flights(lambda m, lat, p: lat == 40, lambda m, lat, p: lat == 40, 0.2, 0.2)
    text = _aero_text(same, bounds)
    assert "is not distinguishably changed by them (0.50 with, 0.50 without; ratio 1" in text
    assert "0 lower with them, 0 higher with them, 1 not distinguishable" in text
    assert "higher with them (" not in text
    # fewer plants fail with them: better
    better = _aero_flights(lambda m, lat, p: True, lambda m, lat, p: lat == 40, 0.3, 0.2)
    text = _aero_text(better, bounds)
    assert "over the grid is lower with them (0.50 with, 1.00 without" in text
    assert "gust in still air is lower with them" in text
    # overlapping intervals: not distinguishable, whatever the points
    on = _boundary([10.0, 20.0, 5.0], vehicle="paper", aero=True, interval=[(10.0, 20.0)] * 3)
    text = _aero_text(same, pd.concat([off, on]))
    assert "lower in 0, higher in 0 and not distinguishable (intervals overlapping) in 3" in text
    assert rt.aero_lines(off, pd.DataFrame(columns=["comparison"])) == []  # none with them


def _calm(converged):
    return pd.DataFrame(
        [
            {
                **CFG,
                "controller": c,
                MEAN: 0.0,
                W20: 0.0,
                LATENCY: 0.0,
                "plants": 4,
                "converged": n,
                "diverged": 4 - n,
                "lost": 0,
                "unsettled": 0,
            }
            for c, n in zip(("pid", "smc"), converged)
        ]
    )


def test_the_calm_cell_line_names_the_configurations_that_do_not_fly_it():
    text = "\n".join(rt.calm_lines(_calm([4, 4])))
    assert "Every one of the 2 configurations flies its calm cell (mean wind 0 m/s" in text
    assert "all 4 plants of each converged" in text
    text = "\n".join(rt.calm_lines(_calm([4, 1])))
    assert "1 of 2 configurations do not fly their calm cell" in text
    assert "crazyflie (aero), hold, smc (1 of 4 converged; 3 diverged, 0 lost" in text
    assert "the other 1 converged with every plant there" in text and "Every one" not in text


def _gust_pairs(verdict="better"):
    """gust_paired rows for :func:`_gust`'s tables (pid and smc on ``paper`` and ``paper
    (aero)``), every one with ``verdict``; the ends as the tables give them."""
    ends = {
        (False, "peak"): ("pid", "smc"),
        (True, "peak"): ("smc", "pid"),
        (False, "not recovered"): ("pid", "smc"),
        (True, "not recovered"): ("pid", "smc"),
    }
    hi = 0.9 if verdict == "better" else 1.1
    return pd.DataFrame(
        [
            {
                "vehicle": "paper",
                "aero": aero,
                "comparison": comparison,
                "candidate": a,
                "against": b,
                "statistic": comparison,
                "baseline": b,
                "ratio": 0.5,
                "ci95 lo": 0.4,
                "ci95 hi": hi,
                "verdict": verdict,
                "plants": 40,
            }
            for (aero, comparison), (a, b) in ends.items()
        ]
    )


def test_the_gust_lines_name_the_smallest_and_largest_peak_only_when_paired_apart():
    g = pd.concat([_gust(0.2, 0.3), _gust(0.4, 0.1, controller="smc")])
    pairs = _gust_pairs()
    text = "\n".join(gust_lines(g, pairs))
    assert "* paper: smallest peak deviation after the gust in still air pid 0.2 m" in text
    assert "largest smc 0.4 m (recovered in 1.5 s, median; not recovered 0%); paired over" in text
    assert "pid against smc: ratio 0.5 (95 % CI 0.4-0.9 over 40 plants): better." in text
    assert "* paper (aero): smallest peak deviation after the gust in still air smc 0.1 m" in text
    assert "the share not recovered goes from 25% (pid) to 25% (smc)" not in text
    assert "Over every wind condition 25% did not recover, for each controller (pid against" in text
    assert (
        "Over every wind condition the share not recovered goes from 50% (pid) to 50%" not in text
    )
    g.loc[(g.controller == "smc") & ~g.aero, "every wind: not recovered"] = 0.75
    assert "goes from 50% (pid) to 75% (smc); paired over the plants" in "\n".join(
        gust_lines(g, pairs)
    )
    g.loc[g.controller == "smc", "still air: recovery [s]"] = np.nan
    assert "never recovered" in "\n".join(gust_lines(g, pairs))
    g.loc[g.controller == "smc", "still air: recovery [s]"] = 0.0
    assert "largest smc 0.4 m (never left the recovery band" in "\n".join(gust_lines(g, pairs))
    # the same points, their intervals covering 1: named against each other, not ranked
    text = "\n".join(gust_lines(g, _gust_pairs("not distinguishable")))
    assert "smallest" not in text and "largest" not in text and "goes from" not in text
    assert "* paper: peak deviation after the gust in still air pid 0.2 m (" in text
    assert "against smc 0.4 m (never left the recovery band, median; not recovered 0%): not" in text
    assert "the share not recovered, 50% (pid) against 75% (smc), is not distinguishable" in text


def _faults(fractions_out, controller="pid"):
    rows = []
    for fr in (1.0, 0.5, 0.0):
        out = fr in fractions_out
        rows.append(
            {
                "vehicle": "crazyflie",
                "controller": controller,
                "fraction": fr,
                "first channel out of bounds": "theta" if out else "none",
                "t out [s]": 2.1 if out else np.nan,
                "diverged": out,
                "t_diverged [s]": 2.2 if out else np.nan,
                "reason": "angle-bound" if out else "none",
            }
        )
    return pd.DataFrame(rows)


def test_the_fault_line_follows_the_first_fraction_that_fails():
    text = "\n".join(rt.fault_lines(_faults({0.0})))
    assert "crazyflie: pid flies down to 0.5; at 0 theta leaves its bounds at 2.1 s" in text
    assert "(diverged at 2.2 s)" in text
    text = "\n".join(rt.fault_lines(_faults({0.5, 0.0})))
    assert "pid flies down to 1; at 0.5 theta" in text
    assert "at every fraction down to 0" in "\n".join(rt.fault_lines(_faults(set())))
    assert "does not fly even at 1" in "\n".join(rt.fault_lines(_faults({1.0, 0.5, 0.0})))


def _payload(change_smc):
    rows = []
    for c, change, peak in (("pid", 1.0, 0.01), ("smc", change_smc, 0.5)):
        for dm in (0.012, -0.012):
            rows.append(
                {
                    "vehicle": "crazyflie",
                    "controller": c,
                    "dm [kg]": dm,
                    "peak z error [m]": peak,
                    "change / (dm g)": change,
                    "diverged": False,
                }
            )
    return pd.DataFrame(rows)


def test_the_payload_line_says_which_hover_thrust_carries_the_new_mass():
    text = "\n".join(rt.payload_lines(_payload(1.01)))
    assert "within 0.02 of 1) after every step for pid, smc; every controller carries it" in text
    assert "largest smc 0.5 m (+0.012 kg), smallest pid 0.01 m (+0.012 kg)" in text
    text = "\n".join(rt.payload_lines(_payload(0.6)))
    assert "after every step for pid; not for smc (0.6 after +0.012 kg), smc (0.6 after" in text


def _falsified(g, mc, trace):
    """A falsify table of one run per pair of worst J (``g``, ``mc``: each run's)."""
    g, mc = np.atleast_1d(g), np.atleast_1d(mc)
    df = pd.DataFrame(
        {
            "method": ["gradient", "montecarlo"] * len(g),
            "J": np.ravel(np.column_stack([g, mc])),
            "repeat": np.repeat(np.arange(len(g)), 2),
        }
    )
    df.attrs["gradient_trace"] = trace
    return df


def test_the_falsify_verdict_and_the_ascent_sentence_follow_the_data():
    from jaxquad.reports.falsify import _verdict

    climbs_surrogate = [
        {"step": 0, "surrogate": float("nan"), "true": 2.0, "worst": 2.0, "nonfinite": 0},
        {"step": 1, "surrogate": 1.0, "true": 2.0, "worst": 2.0, "nonfinite": 0},
        {"step": 5, "surrogate": 3.0, "true": 1.5, "worst": 2.0, "nonfinite": 0},
    ]
    # one run: a ratio and no interval, so no verdict either way
    text = "\n".join(_verdict(_falsified(2.0, 2.5, climbs_surrogate)))
    assert "ratio 0.8 (one run: no interval;" in text and "**not distinguishable**" in text
    assert "from 1 to 3 and the worst true J from 2 to 2: it climbed the smooth law's" in text
    # six runs, the gradient's worst above Monte Carlo's in every one: better
    climbs_true = [dict(climbs_surrogate[1]), dict(climbs_surrogate[2], worst=4.0)]
    g = [4.0, 4.1, 3.9, 4.2, 4.0, 3.8]
    mc = [2.5, 2.4, 2.6, 2.5, 2.3, 2.7]
    text = "\n".join(_verdict(_falsified(g, mc, climbs_true)))
    assert "6 run(s) of each" in text and "**better: it finds worse cases**" in text
    assert "climbed the smooth law's" not in text
    # runs that split: the interval covers 1
    text = "\n".join(_verdict(_falsified(g, [4.1, 4.0, 4.0, 4.1, 3.9, 3.9], climbs_true)))
    assert "**not distinguishable**" in text


def test_the_readme_is_assembled_from_the_tables_of_hand_made_flights():
    from jaxquad.reports.realism import _readme, compute_tables

    cells = [(m, 0.0, lat, p) for m in (0.0, 9.0) for lat in (0, 20) for p in range(2)]
    frames = []
    for aero, bad in ((False, [0, 0, 1, 1, 0, 1, 1, 1]), (True, [1, 0, 1, 1, 1, 1, 1, 1])):
        df = pd.DataFrame(cells, columns=[MEAN, W20, LATENCY, "sample"])
        df["not_converged"] = np.array(bad, bool)
        df["diverged"] = df["not_converged"]
        for ch in ("z", "phi", "theta", "psi"):
            df[f"{ch}.final_error"] = 0.0
        df["pos.peak_deviation"] = 0.3 if aero else 0.2
        df["pos.recovery_time"] = 1.5
        frames.append(
            df.assign(
                vehicle="paper",
                aero=aero,
                reference="hold",
                controller="pid",
                folder=f"paper{'-aero' if aero else ''}_hold_pid",
                tolerance=0.05,
                position_tolerance=2.0,
            )
        )
    flights = pd.concat(frames, ignore_index=True)
    computed = compute_tables(flights)
    raw = {"T": 4.0, "dt": 1e-3, "fixed": {"wind.gust.x.amp": 3.0, "wind.gust.x.start": 1.0}}
    text = _readme(flights, computed, _faults({0.0}), _payload(1.0), raw, "spec.toml")
    assert "`spec.toml` flown for 2 configurations" in text
    assert "mean wind along x `wind.mean.x`: 0, 9 m/s" in text and "2 Monte Carlo plants" in text
    assert "ended more than 2 m from its reference" in text
    assert "1 of 2 configurations do not fly their calm cell" in text
    assert "paper (aero), hold, pid (1 of 2 converged; 1 diverged" in text
    # 2 plants: 1 of 2 holds 50 % in its interval, 2 of 2 does too (Wilson [0.34, 1])
    assert "| paper, hold, pid | 20 [0-20] | 0 [0-20] |" in text
    assert "| paper (aero), hold, pid | 0 [0-20] | 0 [0-20] |" in text
    assert "n = 2 plants in every cell" in text
    # paper: latency 0.75 against mean wind 0.25, but two plants cannot tell them apart
    assert "mean wind and latency are comparable (the larger main effect not" in text
    assert "no factor distinguishably changes the share not converged for 1 of 2 " in text
    assert "paper, hold, pid: the share not converged over the grid is" in text
    assert "the median peak deviation after the gust in still air is higher with them (0.3" in text
    assert "the boundary lower in 0, higher in 0, not distinguishable in 2 wind" in text
    assert "crazyflie: pid flies down to 0.5" in text and "every controller carries it" in text
