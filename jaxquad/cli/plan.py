"""``jaxquad plan --risk P``: the Monte Carlo samples needed to certify a failure probability
(exact one-sided Clopper-Pearson), for 0 .. ``--failures`` observed failures; ``jaxquad plan
--half-width H [--rate P]``: the samples for a two-sided Wilson interval of half-width <= H
on a rate (:func:`jaxquad.studies.certify.samples_for_half_width`)."""

from __future__ import annotations

import math

from jaxquad.errors import ConfigError

NAME = "plan"


#: ``--confidence`` when not given: of the certificate (``--risk``) and of the interval
#: (``--half-width``, the sweep reports' 95 % Wilson interval).
RISK_CONFIDENCE, INTERVAL_CONFIDENCE = 0.99, 0.95


def add_parser(sub) -> None:
    """``jaxquad plan [--risk P] [--half-width H [--rate R]] [--confidence C] [--failures K]``
    (at least one of ``--risk`` and ``--half-width``)."""
    pl = sub.add_parser(
        NAME,
        help="Monte Carlo samples needed to certify a failure probability or to estimate a rate",
    )
    pl.add_argument("--risk", type=float, help="failure probability to certify")
    pl.add_argument(
        "--half-width",
        type=float,
        help="samples for a two-sided Wilson interval of at most this half-width on a rate",
    )
    pl.add_argument(
        "--rate",
        type=float,
        help="the rate --half-width anticipates, in [0, 1] (default: 0.5, the worst case)",
    )
    pl.add_argument(
        "--confidence",
        type=float,
        help=f"confidence level (default {RISK_CONFIDENCE:g} for --risk, "
        f"{INTERVAL_CONFIDENCE:g} for --half-width)",
    )
    pl.add_argument(
        "--failures", type=int, default=3, help="also for 1 .. this many observed failures"
    )


def run(args) -> int:
    from jaxquad.studies.certify import samples_for_half_width, samples_needed

    if args.risk is None and args.half_width is None:
        raise ConfigError("--risk", "missing; give --risk P, --half-width H, or both")
    _check(args)
    if args.risk is not None:
        confidence = RISK_CONFIDENCE if args.confidence is None else args.confidence
        needed = [samples_needed(args.risk, confidence, k) for k in range(args.failures + 1)]
        print(
            f"samples to certify P(failure) <= {args.risk:g} with {confidence:.4g} confidence "
            "(exact one-sided Clopper-Pearson):"
        )
        for k, n in enumerate(needed):
            print(f"  {k} failure{'s' if k != 1 else ''} observed: {n:_} samples")
    if args.half_width is not None:
        from jaxquad.studies.certify import normal_samples

        confidence = INTERVAL_CONFIDENCE if args.confidence is None else args.confidence
        n = samples_for_half_width(args.half_width, args.rate, confidence)
        normal = normal_samples(args.half_width, args.rate, confidence)
        rate = "0.5 (the worst case)" if args.rate is None else f"{args.rate:g}"
        print(
            f"samples for a two-sided {confidence:.4g} Wilson interval of half-width <= "
            f"{args.half_width:g} on a rate of {rate}: {n:_} "
            f"(normal approximation z^2 p (1 - p) / h^2: {normal:_.1f})"
        )
    return 0


def _check(args) -> None:
    """Every flag against its range, before anything is computed or printed."""
    from jaxquad.studies.certify import MAX_FAILURES, MAX_HALF_WIDTH, MIN_HALF_WIDTH, MIN_RISK

    if args.risk is not None and not (math.isfinite(args.risk) and MIN_RISK <= args.risk < 1):
        raise ConfigError(
            "--risk", f"value {args.risk!r} is out of range; allowed: {MIN_RISK:g} <= risk < 1"
        )
    c = args.confidence
    if c is not None and not (math.isfinite(c) and 0 < c < 1):
        raise ConfigError(
            "--confidence", f"value {c!r} is out of range; allowed: 0 < confidence < 1"
        )
    if not 0 <= args.failures <= MAX_FAILURES:
        raise ConfigError(
            "--failures",
            f"value {args.failures} is out of range; allowed: 0 <= failures <= {MAX_FAILURES}",
        )
    h = args.half_width
    if h is not None and not (math.isfinite(h) and MIN_HALF_WIDTH <= h <= MAX_HALF_WIDTH):
        raise ConfigError(
            "--half-width",
            f"value {h!r} is out of range; allowed: {MIN_HALF_WIDTH:g} <= half-width "
            f"<= {MAX_HALF_WIDTH:g}",
        )
    if args.rate is not None:
        if h is None:
            raise ConfigError("--rate", "is read only with --half-width H")
        if not (math.isfinite(args.rate) and 0 <= args.rate <= 1):
            raise ConfigError(
                "--rate", f"value {args.rate!r} is out of range; allowed: 0 <= rate <= 1"
            )
