"""The realism report's gust comparisons are paired over the plants: per airframe, the hold
controller with the smallest still-air median peak deviation against the one with the largest,
and the smallest share not recovered over every wind condition against the largest
(:func:`jaxquad.studies.realism_paired.gust_paired`), each checked against a bootstrap
written here; the sentences (:func:`jaxquad.reports.realism_text.gust_lines`) rank the two
only where the interval excludes 1."""

import numpy as np
import pandas as pd
from scipy import stats

from jaxquad import paired
from jaxquad.reports.realism_gust import gust_lines
from jaxquad.studies.realism_paired import GUST_PEAK, GUST_SHARE, gust_paired
from jaxquad.studies.realism_tables import LATENCY, MEAN, W20, gust_table

N = 40
MEANS = (0.0, 3.0, 6.0, 9.0)
PEAK, RECOVERY = "pos.peak_deviation", "pos.recovery_time"


def _flights(peaks: dict, lost: dict, vehicle="paper", aero=False) -> pd.DataFrame:
    """Hold flights of each controller over four mean winds, one w20, latencies 0 and 40 and
    the plants of ``peaks[controller]`` ((n,) still-air peak deviation [m] per plant; in wind
    scaled up); a flight is not recovered (recovery time NaN) where
    ``lost[controller](mean wind, plant)``."""
    rows = []
    for ctrl, peak in peaks.items():
        for m in MEANS:
            for lat in (0, 40):
                for p, value in enumerate(peak):
                    rows.append(
                        {
                            "vehicle": vehicle,
                            "aero": aero,
                            "reference": "hold",
                            "controller": ctrl,
                            MEAN: m,
                            W20: 0.0,
                            LATENCY: lat,
                            "sample": p,
                            PEAK: value * (1.0 + m),
                            RECOVERY: np.nan if lost[ctrl](m, p) else 1.5,
                        }
                    )
    return pd.DataFrame(rows)


def _row(pairs: pd.DataFrame, comparison: str):
    sel = pairs[pairs["comparison"] == comparison]
    assert len(sel) == 1, comparison
    return sel.iloc[0]


def _numpy_bootstrap(a, b, statistic, seed=7, resamples=20_000):
    """The 95 % percentile interval of statistic(a) / statistic(b) over plants drawn with
    replacement, both arrays resampled with the same plants (numpy only)."""
    idx = np.random.default_rng(seed).integers(0, len(a), (resamples, len(a)))
    r = statistic(a[idx], axis=1) / statistic(b[idx], axis=1)
    return np.percentile(r, [2.5, 97.5])


BASE = np.linspace(0.1, 0.5, N)[np.random.default_rng(1).permutation(N)]
NOISE = np.random.default_rng(2).normal(0.0, 1.0, (3, N))
NEVER = lambda m, p: False  # noqa: E731


def test_the_peak_pairing_matches_a_bootstrap_over_plants_and_excludes_one_when_they_differ():
    # pid's peak is 3 % below smc's on every plant (plants spread 0.1-0.5 m): paired, the
    # spread cancels and the interval lies below 1, though unpaired medians overlap widely
    pid = BASE * 0.97 * (1 + 0.003 * NOISE[0])
    smc = BASE * (1 + 0.003 * NOISE[1])
    pst = BASE * 0.99 * (1 + 0.003 * NOISE[2])  # in between: neither end
    flights = _flights(
        {"smc": smc, "pst": pst, "pid": pid}, dict.fromkeys(("smc", "pst", "pid"), NEVER)
    )
    row = _row(gust_paired(flights), GUST_PEAK)
    assert (row["candidate"], row["against"], row["baseline"]) == ("pid", "smc", "smc")
    assert np.isclose(row["ratio"], np.median(pid) / np.median(smc), rtol=1e-12, atol=0)
    assert np.isclose(row["value"], np.median(pid)) and np.isclose(
        row["against value"], np.median(smc)
    )
    lo, hi = _numpy_bootstrap(pid, smc, np.median)
    assert abs(row["ci95 lo"] - lo) < 2e-3 and abs(row["ci95 hi"] - hi) < 2e-3
    assert hi < 1 and row["ci95 hi"] < 1 and row["verdict"] == "better"
    assert row["plants"] == N
    # resampling each controller's plants on their own would not tell them apart
    unpaired = stats.bootstrap(
        (pid, smc),
        lambda a, b, axis: np.median(a, axis=axis) / np.median(b, axis=axis),
        paired=False,
        vectorized=True,
        method="percentile",
        rng=np.random.default_rng(3),
    ).confidence_interval
    assert unpaired.low < 1 < unpaired.high
    text = "\n".join(gust_lines(gust_table(flights), gust_paired(flights)))
    assert "* paper: smallest peak deviation after the gust in still air pid " in text
    assert "; largest smc " in text
    assert "; paired over the plants, pid against smc: ratio " in text
    assert f"over {N} plants): better." in text


def test_a_peak_interval_covering_one_is_not_distinguishable_and_not_ranked():
    # two controllers whose plants' peaks scatter 10 % about the same values
    pid = BASE * (1 + 0.1 * NOISE[0])
    smc = BASE * (1 + 0.1 * NOISE[1])
    flights = _flights({"pid": pid, "smc": smc}, {"pid": NEVER, "smc": NEVER})
    row = _row(gust_paired(flights), GUST_PEAK)
    small, large = ("pid", "smc") if np.median(pid) <= np.median(smc) else ("smc", "pid")
    assert (row["candidate"], row["against"]) == (small, large)
    a, b = (pid, smc) if small == "pid" else (smc, pid)
    lo, hi = _numpy_bootstrap(a, b, np.median)
    assert lo < 1 < hi and row["ci95 lo"] < 1 < row["ci95 hi"]
    assert row["verdict"] == "not distinguishable"
    text = "\n".join(gust_lines(gust_table(flights), gust_paired(flights)))
    assert "smallest" not in text and "largest" not in text
    assert (
        f"* paper: peak deviation after the gust in still air {small} {np.median(a):.3g} m" in text
    )
    assert f"against {large} {np.median(b):.3g} m (" in text
    assert f": not distinguishable paired over the plants ({small} against {large}: ratio" in text


def _share_flights(lost_pid, lost_smc):
    peaks = {"pid": BASE, "smc": BASE * 1.2}
    return _flights(peaks, {"pid": lost_pid, "smc": lost_smc})


def test_the_share_pairing_matches_scipys_paired_bootstrap_and_flips_the_sentence():
    # pid loses every plant at 9 m/s, smc at 6 and 9 m/s and a third of them at 3 m/s too
    flights = _share_flights(
        lambda m, p: m == 9.0, lambda m, p: m >= 6.0 or (m == 3.0 and p % 3 == 0)
    )
    row = _row(gust_paired(flights), GUST_SHARE)
    assert (row["candidate"], row["against"]) == ("pid", "smc")
    share_pid = np.full(N, 0.25)
    share_smc = np.array([0.75 if p % 3 == 0 else 0.5 for p in range(N)])
    assert np.isclose(row["ratio"], share_pid.mean() / share_smc.mean())
    direct = stats.bootstrap(
        (share_pid, share_smc),
        lambda a, b, axis: np.mean(a, axis=axis) / np.mean(b, axis=axis),
        paired=True,
        vectorized=True,
        method="percentile",
        rng=np.random.default_rng(11),
    ).confidence_interval
    assert abs(row["ci95 lo"] - direct.low) < 5e-3 and abs(row["ci95 hi"] - direct.high) < 5e-3
    assert row["verdict"] == "better" and direct.high < 1
    text = "\n".join(gust_lines(gust_table(flights), gust_paired(flights)))
    ends = f"goes from 25% (pid) to {share_smc.mean():.0%} (smc)"
    assert f"Over every wind condition the share not recovered {ends}" in text
    assert "(smc); paired over the plants, pid against smc: ratio" in text

    # each loses half of the plants at 9 m/s, pid the even ones and smc the odd ones and one
    # more: the shares cannot be told apart
    flights = _share_flights(
        lambda m, p: m == 9.0 and p % 2 == 0, lambda m, p: m == 9.0 and (p % 2 == 1 or p == 0)
    )
    row = _row(gust_paired(flights), GUST_SHARE)
    assert (row["candidate"], row["against"]) == ("pid", "smc")
    share_pid = np.array([0.25 if p % 2 == 0 else 0.0 for p in range(N)])
    share_smc = np.array([0.25 if p % 2 == 1 or p == 0 else 0.0 for p in range(N)])
    lo, hi = _numpy_bootstrap(share_pid, share_smc, np.mean)
    assert lo < 1 < hi and row["ci95 lo"] < 1 < row["ci95 hi"]
    assert row["verdict"] == "not distinguishable"
    text = "\n".join(gust_lines(gust_table(flights), gust_paired(flights)))
    assert "goes from" not in text
    ends = f"{share_pid.mean():.0%} (pid) against {share_smc.mean():.0%} (smc)"
    assert f"the share not recovered, {ends}, is not distinguishable paired over" in text


def test_controllers_tied_at_an_end_of_the_share_are_named_with_it():
    lost = {"pid": lambda m, p: m == 9.0, "st": lambda m, p: m == 9.0, "smc": lambda m, p: m >= 6}
    flights = _flights({c: BASE for c in lost}, lost)
    row = _row(gust_paired(flights), GUST_SHARE)
    assert (row["candidate"], row["against"]) == ("pid", "smc")
    text = "\n".join(gust_lines(gust_table(flights), gust_paired(flights)))
    assert "the share not recovered goes from 25% (pid; also st) to 50% (smc); paired" in text


def test_equal_shares_are_stated_for_each_controller_with_their_pairing():
    flights = _share_flights(lambda m, p: m == 9.0, lambda m, p: m == 9.0)
    row = _row(gust_paired(flights), GUST_SHARE)
    # ties keep the table's order: the first controller against the last
    assert (row["candidate"], row["against"]) == ("pid", "smc")
    assert (row["ratio"], row["ci95 lo"], row["ci95 hi"]) == (1.0, 1.0, 1.0)
    text = "\n".join(gust_lines(gust_table(flights), gust_paired(flights)))
    assert (
        "Over every wind condition 25% did not recover, for each controller (pid against smc: "
        f"ratio 1 (95 % CI 1-1 over {N} plants): not distinguishable)." in text
    )


def test_plants_without_a_finite_peak_are_left_out_of_the_pairing():
    pid, smc = BASE * 0.5, BASE.copy()
    smc[:5] = np.nan  # five plants never saw the gust's window finish under smc
    flights = _flights({"pid": pid, "smc": smc}, {"pid": NEVER, "smc": NEVER})
    row = _row(gust_paired(flights), GUST_PEAK)
    assert row["plants"] == N - 5
    want = paired.paired_ratio(pid[5:], smc[5:], paired.quantile(0.5), "x")
    assert row["ratio"] == want.ratio and (row["ci95 lo"], row["ci95 hi"]) == want.ci95


def test_one_controller_has_no_pairing_and_two_airframes_pair_separately():
    one = _flights({"pid": BASE}, {"pid": NEVER})
    assert gust_paired(one).empty
    text = "\n".join(gust_lines(gust_table(one), gust_paired(one)))
    assert "* paper: peak deviation after the gust in still air pid" in text
    assert "smallest" not in text and "Over every wind condition 0% (pid) did not recover." in text
    both = pd.concat(
        [
            _flights({"pid": BASE * 0.5, "smc": BASE}, {"pid": NEVER, "smc": NEVER}),
            _flights(
                {"pid": BASE, "smc": BASE * 0.5},
                {"pid": NEVER, "smc": NEVER},
                vehicle="crazyflie",
                aero=True,
            ),
        ],
        ignore_index=True,
    )
    pairs = gust_paired(both)
    peaks = pairs[pairs["comparison"] == GUST_PEAK].set_index("vehicle")
    assert peaks.loc["paper", "candidate"] == "pid" and peaks.loc["crazyflie", "candidate"] == "smc"
    assert len(pairs) == 4
