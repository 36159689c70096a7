"""Did tuning help? Each controller of a comparison, tuned, against its own default gains
(its untuned flight, :meth:`~jaxquad.studies.compare.CompareSpec.untuned`: Table I for
the ``table_one`` controllers) on the comparison's population, at every sample time.

Two paired ratios tuned / default over the same plants (:meth:`Plants.pair`): the tuning's
own objective (its ``[tune] statistic``, mean or CVaR, of the per-plant J of its
``[objective]`` weights, :meth:`Plants.objective`) and the share of plants not converged. The
line's word is the objective's verdict: **helped** (the interval below 1), **hurt** (above 1)
or **made no distinguishable difference**; the rows go to ``verdicts.json`` with
``verdict_id`` ``tuning``.
"""

from __future__ import annotations

from jaxquad import paired
from jaxquad.reports.compare_paired import Plants, ci, row

#: The line's word per verdict of the tuning objective's ratio.
HELPED = {
    "better": "helped",
    "worse": "hurt",
    "not distinguishable": "made no distinguishable difference",
}


def objective_statistic(tuning) -> tuple:
    """``(f(x, axis), name)``: the tuning's statistic over the plants (:mod:`jaxquad.paired`)."""
    if tuning.statistic == "cvar":
        return paired.cvar(tuning.cvar_level), f"CVaR {tuning.cvar_level:g} of J"
    return paired.mean, "mean of J"


def header(spec) -> str:
    """What the lines below compare, and how their word is chosen (from the spec)."""
    t = spec.tuning
    _, name = objective_statistic(t)
    left_out = (
        f"; its (3.4) penalty (stability_weight {t.stability_weight:g}) left out: the flights "
        "do not record the deficit"
        if t.stability_weight > 0
        else ""
    )
    return (
        f"Each controller tuned against its own default gains on this population: the "
        f"tuning's objective, {name} (J per plant: the tuning's [objective] weights times "
        f"its indices; a diverged flight's J infinite{left_out}), tuned/default, and the "
        "share of plants not converged; tuning **helped** where the objective's interval "
        "lies below 1, **hurt** where above, else it **made no distinguishable difference**."
    )


def tuning_lines(spec, plants: Plants) -> tuple[list[str], list[dict]]:
    """One line per controller whose tuned and untuned flights were both flown: at every
    common sample time the objective's and the not-converged share's ratio tuned/default,
    then the word of each sample time. Returns the lines and the rows of
    ``verdicts.json``."""
    t = spec.tuning
    statistic, name = objective_statistic(t)
    horizon = float(spec.population.settings.T)

    def objective(flight, dt):
        return plants.objective(flight, dt, t.weights, horizon)

    lines, rows = [], []
    for c in spec.controllers:
        tuned, untuned = f"{c}-tuned", spec.untuned(c)
        if tuned not in plants.flights() or untuned not in plants.flights():
            continue
        dts = [dt for dt in plants.sample_times(tuned) if plants.has(untuned, dt)]
        parts, words = [], {}
        for dt in dts:
            J = plants.pair(tuned, untuned, dt, objective, statistic, f"tuning objective, {name}")
            fail = plants.pair(
                tuned, untuned, dt, plants.not_converged, paired.failure_rate, "not-converged share"
            )
            parts.append(
                f"dt = {dt:g} ms: {name} tuned/default = {ci(J)}; not-converged share "
                f"tuned/default = {ci(fail)}"
            )
            words.setdefault(HELPED[J.verdict], []).append(f"{dt:g} ms")
            rows += [row(p, tuned, "tuning", dt) for p in (J, fail)]
        if not parts:
            continue
        gains = "Table I" if c in spec.table_one else "default"
        said = "; ".join(f"{word} at {', '.join(at)}" for word, at in words.items())
        lines.append(
            f"* {c} (tuned against its {gains} gains, `{untuned}`): "
            + "; ".join(parts)
            + f": tuning **{said}**"
        )
    return lines, rows
