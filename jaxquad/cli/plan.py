"""``jaxquad plan --risk P``: the Monte Carlo samples needed to certify a failure probability
(exact one-sided Clopper-Pearson), for 0 .. ``--failures`` observed failures."""

from __future__ import annotations

import math

from jaxquad.errors import ConfigError

NAME = "plan"


def add_parser(sub) -> None:
    """``jaxquad plan --risk P [--confidence C] [--failures K]``."""
    pl = sub.add_parser(NAME, help="Monte Carlo samples needed to certify a failure probability")
    pl.add_argument("--risk", type=float, required=True, help="failure probability to certify")
    pl.add_argument("--confidence", type=float, default=0.99, help="confidence level")
    pl.add_argument(
        "--failures", type=int, default=3, help="also for 1 .. this many observed failures"
    )


def run(args) -> int:
    from jaxquad.studies.certify import MAX_FAILURES, MIN_RISK, samples_needed

    if not (math.isfinite(args.risk) and MIN_RISK <= args.risk < 1):
        raise ConfigError(
            "--risk", f"value {args.risk!r} is out of range; allowed: {MIN_RISK:g} <= risk < 1"
        )
    if not (math.isfinite(args.confidence) and 0 < args.confidence < 1):
        raise ConfigError(
            "--confidence",
            f"value {args.confidence!r} is out of range; allowed: 0 < confidence < 1",
        )
    if not 0 <= args.failures <= MAX_FAILURES:
        raise ConfigError(
            "--failures",
            f"value {args.failures} is out of range; allowed: 0 <= failures <= {MAX_FAILURES}",
        )
    needed = [samples_needed(args.risk, args.confidence, k) for k in range(args.failures + 1)]
    print(
        f"samples to certify P(failure) <= {args.risk:g} with {args.confidence:.4g} confidence "
        "(exact one-sided Clopper-Pearson):"
    )
    for k, n in enumerate(needed):
        print(f"  {k} failure{'s' if k != 1 else ''} observed: {n:_} samples")
    return 0
