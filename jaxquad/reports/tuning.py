"""A tuning run's report: ``summary.md``, ``convergence.png`` and ``sensitivity.png``
(:mod:`jaxquad.reports.tuning_sensitivity`; the paired comparisons' lines:
:mod:`jaxquad.reports.tuning_paired`).

Everything here reads the tuner's data (:class:`~jaxquad.tuning.loop.TuneResult` and the
held-out :class:`~jaxquad.tuning.heldout.Comparison`), so a notebook can redraw it from a
finished run; :func:`jaxquad.runs.tune.run_tuning` calls :func:`write_report`.
"""

from __future__ import annotations

import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from jaxquad.physics.presets import vehicle_lines  # noqa: E402
from jaxquad.reports.tuning_paired import (  # noqa: E402
    paired_lines,
    seeds_cell,
    seeds_note,
    verdict_line,
)
from jaxquad.reports.tuning_sensitivity import (  # noqa: E402
    FIGURE,
    sensitivity_figure,
    sensitivity_lines,
)
from jaxquad.spec.tune import TuneSpec  # noqa: E402
from jaxquad.spec.tune_options import Method  # noqa: E402
from jaxquad.spec.values import public_key  # noqa: E402
from jaxquad.tuning.baselines import population_size  # noqa: E402
from jaxquad.tuning.heldout import Comparison  # noqa: E402
from jaxquad.tuning.loop import TuneResult  # noqa: E402

#: The files :func:`write_report` writes in OUT (and :data:`FIGURE`, ``sensitivity.png``,
#: where the comparison holds the tuned gains' scans).
REPORT_FILES = ("summary.md", "convergence.png")


def write_report(spec: TuneSpec, result: TuneResult, comparison: Comparison, out: str) -> None:
    """Write ``OUT/convergence.png``, ``OUT/sensitivity.png`` (with the scans) and
    ``OUT/summary.md`` (OUT must exist)."""
    convergence_figure(spec, result, os.path.join(out, "convergence.png"), comparison)
    if comparison.sensitivity:
        sensitivity_figure(
            comparison.sensitivity, os.path.join(out, FIGURE), f"tuning {spec.sweep.name}"
        )
    write_summary(spec, result, comparison, os.path.join(out, "summary.md"))


def convergence_figure(
    spec: TuneSpec, result: TuneResult, path: str, comparison: Comparison | None = None
) -> None:
    """The robust objective on the training plants (the tuner's smooth and true law, every
    CMA-ES and TPE run's best so far, true law) against iterations and against wall time,
    and the gradient norm per iteration, log scales, as a PNG at ``path``; min-max's
    adversary rounds as dotted lines. The baselines' rollouts are shown as iterations of
    the tuner's cost (2 rollouts per training plant an iteration)."""
    h = result.history
    steps = [e["step"] for e in h]
    fig, ax = plt.subplots(1, 3, figsize=(14, 3.8))
    wall = _iteration_walls(result)
    per_iteration = 2 * spec.sweep.samples
    _draw_tuner(spec, result, ax, steps, wall, per_iteration)
    searched = not spec.options.method.gradient_steps  # the history is the search's curve
    for label, c in (comparison.curves if comparison is not None else {}).items():
        line = ax[0].semilogy(
            [r / per_iteration for r in c["rollouts"]], c["objective"], lw=0.9, label=label
        )
        ax[1].semilogy(c["wall_s"], c["objective"], lw=0.9, color=line[0].get_color())
    for i, r in enumerate(result.rounds):  # min-max: the training set changes after these
        ax[0].axvline(
            r.step + 0.5, color="grey", ls=":", lw=0.8, label="adversary round" if not i else None
        )
    ax[0].set_xlabel("iteration (global search, baselines: rollouts / 2 per training plant)")
    ax[1].set_xlabel("wall time [s] (compilation included)")
    for a in ax[:2]:
        a.set_ylabel(f"robust objective ({spec.options.statistic.value}), training plants")
    ax[0].legend(fontsize=7)
    if searched:
        ax[2].text(0.5, 0.5, "no gradient:\nderivative-free method", ha="center", va="center")
        ax[2].set_yticks([])
    else:
        ax[2].semilogy(steps, [max(e["grad_norm"], 1e-12) for e in h], ".", ms=3)
    ax[2].set_xlabel("iteration")
    ax[2].set_ylabel("gradient norm (log-gains)")
    for a in ax:
        a.grid(alpha=0.3)
    fig.suptitle(f"tuning {spec.sweep.name}: {spec.sweep.settings.controller} law", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def _draw_tuner(spec: TuneSpec, result: TuneResult, ax, steps, wall, per_iteration) -> None:
    """The tuner's curves on the objective panels: its global search (black) and, for a
    method with gradient steps, every start's smooth-law and true-law objective after it."""
    h = result.history
    g = result.global_search
    if g:  # the method's global phase, before its first gradient iteration
        line = ax[0].semilogy(
            [r / per_iteration for r in g["rollouts"]],
            g["objective"],
            lw=1.4,
            color="k",
            label=f"tuner, {spec.options.method.value} search (true law)",
        )
        ax[1].semilogy(g["wall_s"], g["objective"], lw=1.4, color=line[0].get_color())
    offset = g["rollouts"][-1] / per_iteration if g else 0.0
    searched = not spec.options.method.gradient_steps  # the history is the search's curve
    for start in sorted({e.get("start", 0) for e in h} if not searched else ()):
        rows = [i for i, e in enumerate(h) if e.get("start", 0) == start]
        tag = f" (start {start})" if start else ""
        for x, a in (([offset + steps[i] for i in rows], ax[0]), ([wall[i] for i in rows], ax[1])):
            first = a.semilogy(
                x,
                [h[i]["objective"] for i in rows],
                lw=0.9,
                label=None if start else "tuner, smooth law (gradient)",
            )
            a.semilogy(
                x,
                [h[i]["true_objective"] for i in rows],
                lw=0.9,
                ls="--",
                color=first[0].get_color(),
                label=None if start else "tuner, true law" + tag,
            )


def _iteration_walls(result: TuneResult) -> list[float]:
    """The tuner's wall time after each iteration [s]; a result saved without them (before
    ``marks``) spreads its wall time evenly over the iterations."""
    if len(result.marks) == len(result.history):
        return [float(m[1]) for m in result.marks]
    n = len(result.history)
    return [result.wall_s * (i + 1) / max(n, 1) for i in range(n)]


def write_summary(spec: TuneSpec, result: TuneResult, comparison: Comparison, path: str) -> None:
    """``summary.md``: the setup, the held-out table, the paired comparisons and the
    sentences they decide, what the plants do not pin down, and the gains of every set."""
    lines = [
        f"# Tuning `{spec.sweep.name}`",
        "",
        spec.sweep.description,
        "",
        "Generated by `jaxquad tune`; do not edit by hand.",
        "",
        *_setup_lines(spec, result, comparison),
        "",
        *_heldout_table(comparison),
        "",
        *([seeds_note(comparison), ""] if comparison.seed_spread else []),
        *paired_lines(comparison),
        *_target_lines(comparison),
        *_verdict_lines(comparison),
        *_minmax_lines(spec, comparison),
        *sensitivity_lines(comparison.sensitivity, spec.options.random_search_box),
        "## Gains",
        "",
        *_gains_table(spec, comparison),
        "",
        "![convergence](convergence.png)",
        "",
    ]
    with open(path, "w") as fh:
        fh.write("\n".join(lines))


def _setup_lines(spec: TuneSpec, result: TuneResult, comparison: Comparison) -> list[str]:
    """The bullet list: settings, tuned gains, objective, training, held-out plants."""
    s = spec.sweep.settings
    o = spec.options
    objective = " + ".join(
        f"{w:g}*{ch}.{t}" for ch, terms in spec.weights.items() for t, w in terms.items()
    )
    lines = [
        *vehicle_lines(spec.sweep.vehicle),
        f"* law `{s.controller}`, reference `{s.reference}`, "
        + (f"outer loop `{s.outer}`, " if s.position else "")
        + f"T = {s.T:g} s, dt = {s.dt:g} s, {'float64' if s.x64 else 'float32'}",
        f"* tuned: {', '.join(public_key(k) for k in spec.keys)} (log space)",
        f"* objective per plant: {objective} + {o.diverged_penalty:g}*diverged; over plants: "
        f"{o.statistic.value}" + (f" at level {o.cvar_level:g}" if o.cvar else ""),
        _training_line(spec, result),
        f"* result chosen on {o.validation_plants} validation plants (seed "
        f"{spec.validation_seed}, neither training nor held-out plants, TRUE law): the "
        "candidate of least `val_score` (`history.parquet`), the early stop counted on it",
        f"* held-out: {spec.heldout_samples} plants (seed {spec.heldout_seed}), TRUE law; random "
        f"search: log-uniform in [g/{o.random_search_box:g}, g*{o.random_search_box:g}] "
        f"around the initial gains, best on the training plants, "
        f"{comparison.random_search_wall_s:.0f} s",
    ]
    if any(lab.startswith("CMA-ES") for lab in comparison.labels):
        lam = population_size(len(spec.keys))
        lines.append(
            f"* baselines in the same box and log-gain offsets, true law on the training "
            f"plants, each result chosen on the validation plants as the tuner's: CMA-ES (`cmaes`, mean at the initial gains, sigma0 = "
            f"ln({o.random_search_box:g})/2, population {lam}) and TPE (`optuna`, multivariate, "
            f"constant liar, {lam} trials asked per batch); one batched evaluation per "
            "population; "
            + (
                "one run (one seed) per row"
                if comparison.seeds == 1
                else f"{comparison.seeds} seeds per search, the row the first"
            )
        )
    lines.append(
        "* wall time: of finding each gain set (the tuner's optimisation; each search on the "
        "training plants, compilation included where a batch shape was compiled first, "
        "except the true-law batch of one population, compiled before the tuner's clock "
        "starts and shared by every search; held-out scoring excluded)"
    )
    if comparison.stability_holds is not None:
        lines.append(
            f"* objective includes {o.stability_weight:g} x the (3.4) deficit of each "
            "tuned channel (a posteriori bounds); last column: share of held-out plants "
            "on which (3.4) holds in every tuned channel"
        )
    return lines


def _training_line(spec: TuneSpec, result: TuneResult) -> str:
    """The training bullet: the method, plants, optimiser, gradient, options in use, cost."""
    o = spec.options
    cost = f"{len(result.history)} batches, {result.rollouts} rollouts, {result.wall_s:.0f} s"
    if o.method in (Method.CMAES, Method.SEP_CMAES):
        name = "sep-CMA-ES (diagonal covariance)" if o.method is Method.SEP_CMAES else "CMA-ES"
        return (
            f"* method `{o.method.value}`: {name} alone on the {spec.sweep.samples} training plants "
            f"(true law), at most {o.global_rollouts} rollouts and {o.steps} batches of one "
            f"population, stopped after "
            f"{o.global_patience} generations without a {o.min_improvement:g} relative "
            f"improvement; {cost}"
        )
    if o.method is Method.TPE_CMAES:
        return (
            f"* method `tpe-cmaes`: TPE (optuna) over the box for half of at most "
            f"{o.global_rollouts} rollouts and {o.steps} batches of one population, then "
            f"CMA-ES from TPE's best candidate (step "
            f"ln({o.random_search_box:g})/8, stopped after {o.global_patience} generations "
            f"without a {o.min_improvement:g} relative improvement), both on the "
            f"{spec.sweep.samples} training plants, true law; {cost}"
        )
    iterations = len({e["step"] for e in result.history})
    head = {
        Method.GRADIENT: "* method `gradient` (one start)",
        Method.MULTISTART: (
            f"* method `multistart`: {o.starts} starts at once (one batch of starts x "
            f"plants), the initial gains and the best of a quasi-random screen of "
            f"{o.init_candidates or 8 * o.starts} gain sets"
        ),
        Method.CMAES_GRADIENT: (
            f"* method `cmaes-gradient`: CMA-ES ({o.global_rollouts} rollouts budgeted, "
            f"true law), then its {o.starts} best distinct candidates polished at once by "
            "the gradient"
        ),
    }[o.method]
    if o.method is not Method.GRADIENT:
        head += f", {o.sensitivities}-mode sensitivities"
    return f"{head}; {_gradient_line(spec, result)}; {iterations} iterations, {cost}"


def _gradient_line(spec: TuneSpec, result: TuneResult) -> str:
    """What the gradient iterations use: plants, optimiser, gradient, options in use."""
    s = spec.sweep.settings
    o = spec.options
    if o.chain:
        optimiser = f"optax chain {[c['transform'] for c in o.chain]}"
    else:
        optimiser = f"optax {o.optimizer} lr {o.learning_rate:g}, clip {o.clip:g}"
    extras = ""
    if s.truncate_gradient:
        extras += f", backprop truncated every {s.checkpoint_every} samples"
    if o.init_candidates and o.method is Method.GRADIENT:
        extras += f", multi-start from the best of {o.init_candidates} random gain sets"
    if o.backtrack:
        extras += f", true-law backtracking (factor {o.backtrack_factor:g})"
    if o.adversary is not None:
        a = o.adversary
        extras += (
            f", min-max: after every {a.every} iterations {a.steps} ascent steps (lr "
            f"{a.learning_rate:g}) from the {a.starts} worst training plants, the {a.keep} "
            f"worst found join a pool of at most {a.pool} ({len(result.rounds)} rounds, "
            f"{sum(r.rollouts for r in result.rounds)} rollouts)"
        )
    masked = sum(e.get("masked") or 0 for e in result.history)
    extras += (
        f", {masked} plant gradients masked over {len(result.history)} steps x starts "
        "(diverged or not finite; `masked` in `history.parquet`)"
    )
    return (
        f"training: {spec.sweep.samples} plants per step "
        f"({'resampled' if o.resample else 'fixed'}), {optimiser}, gradient "
        f"`{o.gradient.value}` of width eps {o.eps_start:g} -> {o.eps_end:g}{extras}"
    )


def _verdict_lines(comparison: Comparison) -> list[str]:
    """The plain statement of whether the tuning paid off (and what to change if not), as
    the paired comparisons decided it (:func:`~jaxquad.tuning.verdicts.verdict`)."""
    if not comparison.warnings:
        return [verdict_line(comparison), ""]
    return [f"**Warning**: {w}" for w in comparison.warnings] + [""]


def _minmax_lines(spec: TuneSpec, comparison: Comparison) -> list[str]:
    """Min-max against plain tuning (mean, CVaR) at the same budget: the held-out mean, CVaR
    and worst plant of the initial, tuned (min-max) and plain gains, and the verdict."""
    if not comparison.minmax:
        return []
    rows = [0, 1, len(comparison.labels) - 2, len(comparison.labels) - 1]
    level = spec.options.cvar_level
    lines = [
        "## Min-max against plain robust tuning",
        "",
        "The tuned gains above are min-max's (`[tune] adversary`); plain tuning ran without "
        "the adversary, with the mean and with CVaR, for as many iterations as fit the same "
        "rollouts. Held-out plants, true law; worst plant: the largest per-plant J.",
        "",
        f"| gains | held-out mean | held-out CVaR {level:g} | worst held-out plant | rollouts |",
        "|---|---|---|---|---|",
    ]
    for i in rows:
        lines.append(
            f"| {comparison.labels[i]} | {comparison.heldout_mean[i]:.5g} | "
            f"{comparison.heldout_cvar[i]:.5g} | {comparison.heldout_worst[i]:.5g} | "
            f"{comparison.rollouts[i]} |"
        )
    return [*lines, "", comparison.minmax, ""]


def _target_lines(comparison: Comparison) -> list[str]:
    """The answers to the targets against the baselines
    (:func:`~jaxquad.tuning.verdicts.wall_time_target`, :func:`~jaxquad.tuning.verdicts.cmaes_target`,
    for a gradient method :func:`~jaxquad.tuning.verdicts.gradient_goal`)."""
    texts = (comparison.gradient_goal, comparison.wall_target, comparison.target)
    return [t for t in texts if t for t in (t, "")]


def _heldout_table(comparison: Comparison) -> list[str]:
    """Held-out objective, change against the initial gains (negative: better), rollouts and
    wall time per gain set (and the (3.4) share)."""
    holds = comparison.stability_holds
    seeded = bool(comparison.seed_spread)
    wall = comparison.wall_s or [float("nan")] * len(comparison.labels)
    lines = [
        "| gains | held-out robust objective | change vs initial | rollouts | wall time [s] |"
        + (" seeds |" if seeded else "")
        + (" (3.4) holds |" if holds is not None else ""),
        "|---|---|---|---|---|"
        + ("---|" if seeded else "")
        + ("---|" if holds is not None else ""),
    ]
    rows = zip(
        comparison.labels,
        comparison.heldout_objective,
        comparison.change_vs_initial,
        comparison.rollouts,
        wall,
    )
    for i, (lab, v, r, n, w) in enumerate(rows):
        lines.append(
            f"| {lab} | {v:.5g} | {r:+.1%} | {n} | {'-' if i == 0 else f'{w:.1f}'} |"
            + (f" {seeds_cell(comparison, lab)} |" if seeded else "")
            + (f" {holds[i]:.0%} |" if holds is not None else "")
        )
    return lines


def _gains_table(spec: TuneSpec, comparison: Comparison) -> list[str]:
    """One row per tuned gain, one column per gain set."""
    labels = comparison.labels
    lines = ["| gain | " + " | ".join(labels) + " |", "|---|" + "---|" * len(labels)]
    for k in spec.keys:
        pk = public_key(k)
        lines.append(
            f"| {pk} | " + " | ".join(f"{comparison.gains[lab][pk]:.4g}" for lab in labels) + " |"
        )
    return lines
