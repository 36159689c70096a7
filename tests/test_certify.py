"""Certificates of a failure probability against closed forms: the Clopper-Pearson bound
against scipy.stats.beta's quantile, the zero-failure sample size against
ln(1 - confidence) / ln(1 - risk), and the planner's size as the smallest that certifies."""

import math

import pytest
from scipy.stats import beta, norm

from jaxquad.cli import main
from jaxquad.errors import ConfigError
from jaxquad.studies.certify import (
    clopper_pearson_upper,
    samples_for_half_width,
    samples_needed,
    wilson_half_width,
)


@pytest.mark.parametrize("k, n", [(0, 10), (0, 4600), (1, 100), (3, 1000), (17, 250), (99, 100)])
@pytest.mark.parametrize("confidence", [0.9, 0.95, 0.99])
def test_clopper_pearson_equals_the_beta_quantile(k, n, confidence):
    assert clopper_pearson_upper(k, n, confidence) == pytest.approx(
        beta.ppf(confidence, k + 1, n - k), rel=1e-9
    )
    assert clopper_pearson_upper(n, n, confidence) == 1.0


@pytest.mark.parametrize(
    "risk, confidence", [(0.01, 0.99), (0.001, 0.95), (0.05, 0.9), (1e-4, 0.999)]
)
def test_zero_failure_sample_size_is_the_closed_form(risk, confidence):
    assert samples_needed(risk, confidence) == math.ceil(
        math.log(1 - confidence) / math.log(1 - risk)
    )


@pytest.mark.parametrize("k", [1, 2, 5, 20])
def test_the_planned_size_is_the_smallest_that_certifies(k):
    n = samples_needed(0.01, 0.99, k)
    assert beta.ppf(0.99, k + 1, n - k) <= 0.01 < beta.ppf(0.99, k + 1, n - 1 - k)


def test_plan_cli_and_its_bad_input(capsys):
    assert main(["plan", "--risk", "0.01", "--confidence", "0.99", "--failures", "1"]) == 0
    out = capsys.readouterr().out
    assert "0 failures observed: 459 samples" in out and "1 failure observed: 662 samples" in out
    for bad in (
        ["--risk", "1.5"],
        ["--risk", "0.01", "--confidence", "1"],
        ["--risk", "0.1", "--failures", "-1"],
    ):
        assert main(["plan", *bad]) == 2
        err = capsys.readouterr()
        assert err.out == "" and len(err.err.strip().splitlines()) == 1
    with pytest.raises(ConfigError, match="failures"):
        clopper_pearson_upper(5, 3)


@pytest.mark.parametrize("h, p", [(0.05, None), (0.02, 0.1), (0.1, 0.3), (0.01, 0.5), (0.03, 0.0)])
@pytest.mark.parametrize("confidence", [0.9, 0.95])
def test_the_half_width_plan_is_the_smallest_n_whose_wilson_interval_is_that_narrow(
    h, p, confidence
):
    n = samples_for_half_width(h, p, confidence)
    rate = 0.5 if p is None else p
    z = norm.ppf(0.5 + confidence / 2)

    def half(m):  # the Wilson score interval's half-width, written out
        return z * math.sqrt(rate * (1 - rate) / m + z * z / (4 * m * m)) / (1 + z * z / m)

    assert half(n) <= h < half(n - 1)
    assert wilson_half_width(n, rate, confidence) == pytest.approx(half(n), rel=1e-12)
    if 0.05 < rate < 0.95 and h <= 0.05:  # away from 0 and 1: near the normal approximation
        assert n == pytest.approx(z * z * rate * (1 - rate) / h**2, rel=0.05)


def test_the_half_width_plan_cli_and_its_bad_input(capsys):
    assert main(["plan", "--half-width", "0.05"]) == 0
    out = capsys.readouterr().out
    assert f": {samples_for_half_width(0.05):_} (normal approximation" in out
    for bad, field in (
        (["--half-width", "0"], "half_width"),
        (["--half-width", "0.7"], "half_width"),
        (["--half-width", "0.05", "--rate", "1.5"], "rate"),
        (["--half-width", "0.05", "--confidence", "0"], "confidence"),
    ):
        assert main(["plan", *bad]) == 2
        err = capsys.readouterr()
        assert err.out == "" and field.replace("_", "-") in err.err.replace("_", "-")
