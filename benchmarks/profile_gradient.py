"""Where the tuning gradient's time goes: the loops of value_and_grad, kernel by kernel (issue 5).

For the objective of ``sweeps/tune_equivalent.toml`` (smooth law, float32), the same
configuration as ``gradient_cost.py`` (plants split over all CPU devices, the scan checkpointed
every 100 control samples), compiles the forward objective and ``jax.value_and_grad`` of it,
times both without the profiler, and reads the optimised HLO of the gradient: every ``while``
loop body is one pass of the memory-bounded reverse mode,

* ``forward``: the outer forward, one step per iteration (it keeps one carry per block);
* ``block recompute``: in the backward pass, each block's steps run forward again, storing
  each step's carry;
* ``step backward``: each step is re-evaluated from its carry (its linearisation) and
  transposed;
* ``per block`` loops: the bookkeeping around the inner ones (carry stores and reads).

For each loop: kernels (fusions and copies) per execution, executions per control step (the
loops' trip counts, which XLA records in the HLO), kernels per step and device, split by kind
and by source function as in ``profile_step.py``. The wall time per step against the kernel
count shows what the ratio to the forward is made of. No profiler is involved: the counts
are structural, the times are plain wall-clock medians.

    python benchmarks/profile_gradient.py                # N = 1000, T = 10 s
    python benchmarks/profile_gradient.py --n 200 --T 1 --out /tmp/profile_gradient.md
"""

from __future__ import annotations

import argparse
import collections
import functools
import os
import re
import statistics
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, HERE)

from gradient_cost import objective_pair, time_alternately  # noqa: E402
from profile_step import (  # noqa: E402
    _computations,
    _machine,
    kernel_table,
    rerun_with_xla_flags,
    write_report,
)

CHECKPOINT_EVERY = 100


def _role(op_names: list[str], nested: int) -> str:
    """Which pass a while body is, from its kernels' op_name metadata (jax's transformation
    path: ``jvp(...)`` for the forward, ``transpose(jvp(...))`` for the backward)."""
    if nested:
        return "per block"
    backward = sum("transpose(" in n for n in op_names) > len(op_names) / 2
    if not backward:
        return "forward"
    # inside the backward, the step's own rematerialisation adds a second checkpoint level
    two_levels = sum(n.count("/checkpoint/") >= 2 for n in op_names) > len(op_names) / 2
    return "step backward" if two_levels else "block recompute"


def _executions(hlo: str, comps: dict) -> tuple[dict[str, int], set[str]]:
    """(computation -> how often one call of the entry runs it, the while bodies): a body runs
    its loop's known trip count times per run of the computation holding the loop, and a
    ``call``ed computation once per run of its caller."""
    callers = collections.defaultdict(list)  # callee -> [(caller, factor)]
    bodies = set()
    for parent, body in comps.items():
        for line in body:
            w = re.search(r" while\(.*body=%([\w.\-]+)", line)
            if w:
                trip = re.search(r'"known_trip_count":\{"n":"(\d+)"\}', line)
                if not trip:
                    raise SystemExit(f"while loop {w.group(1)} has no known trip count")
                callers[w.group(1)].append((parent, int(trip.group(1))))
                bodies.add(w.group(1))
            c = re.search(r" call\(.*to_apply=%([\w.\-]+)", line)
            if c:
                callers[c.group(1)].append((parent, 1))
    entry = re.search(r"\nENTRY %([\w.\-]+) ", hlo).group(1)

    @functools.cache
    def runs(comp: str) -> int:
        return 1 if comp == entry else sum(runs(p) * f for p, f in callers.get(comp, ()))

    return {c: runs(c) for c in comps}, bodies


def loops(hlo: str, steps: int) -> list[dict]:
    """While bodies of the optimised HLO with >= 5 kernels: role, kernels per execution,
    executions per control step, kernels by kind and by source function."""
    comps, kt = _computations(hlo), kernel_table(hlo)
    runs, bodies = _executions(hlo, comps)
    out = []
    for name in bodies:
        kernels, op_names, nested = [], [], 0
        for line in comps[name]:
            if " while(" in line:
                nested += 1
            m = re.match(r"\s*(?:ROOT )?%([\w.\-]+) = \S+ (?:fusion|copy)\(", line)
            if m and m.group(1) in kt:
                kernels.append(m.group(1))
                n = re.search(r'op_name="([^"]*)"', line)
                if n:
                    op_names.append(n.group(1))
        if len(kernels) < 5:
            continue
        per_step = runs[name] / steps
        out.append(
            {
                "role": _role(op_names, nested),
                "body": name,
                "kernels": len(kernels),
                "executions_per_step": per_step,
                "kernels_per_step": len(kernels) * per_step,
                "by_kind": dict(collections.Counter(kt[k]["kind"] for k in kernels)),
                "by_where": dict(
                    collections.Counter(kt[k]["where"] for k in kernels).most_common(8)
                ),
            }
        )
    return sorted(out, key=lambda r: -r["kernels_per_step"])


def profile(n: int, T: float, repeats: int = 5) -> dict:
    import jax

    forward, grad, args = objective_pair(n, CHECKPOINT_EVERY, T=T)
    steps = round(T / 1e-3)
    _, walls = time_alternately({"forward": forward, "grad": grad}, args, repeats)
    return {
        "N": n,
        "T": T,
        "steps": steps,
        "devices": len(jax.local_devices()),
        "checkpoint_every": CHECKPOINT_EVERY,
        "wall_s": {k: statistics.median(v) for k, v in walls.items()},
        "walls": walls,
        "loops": {
            name: loops(fn.lower(*args).compile().as_text(), steps)
            for name, fn in (("forward", forward), ("grad", grad))
        },
        "machine": _machine(),
    }


def render(r: dict) -> str:
    steps, dev = r["steps"], r["devices"]
    fwd_us = r["wall_s"]["forward"] / steps * 1e6
    grad_us = r["wall_s"]["grad"] / steps * 1e6
    k_fwd = sum(x["kernels_per_step"] for x in r["loops"]["forward"])
    k_grad = sum(x["kernels_per_step"] for x in r["loops"]["grad"])
    lines = [
        "# Kernel profile of the tuning gradient",
        "",
        f"`python benchmarks/profile_gradient.py --n {r['N']} --T {r['T']}` on {r['machine']}.",
        f"Objective of `sweeps/tune_equivalent.toml` (smooth law, float32), {r['N']:,} plants over {dev} "
        f"devices ({r['N'] // dev:,} each), {steps:,} control steps; value_and_grad with the scan "
        f"checkpointed every {r['checkpoint_every']} samples and each step rematerialised, the forward "
        "unchunked, both compiled as the tuner compiles them; medians of alternated calls without the profiler.",
        "",
        "| | wall [s] | us per step | kernels per step and device | us per kernel |",
        "|---|---|---|---|---|",
        f"| forward | {r['wall_s']['forward']:.3f} | {fwd_us:.1f} | {k_fwd:.0f} | {fwd_us / k_fwd:.2f} |",
        f"| value_and_grad | {r['wall_s']['grad']:.3f} | {grad_us:.1f} | {k_grad:.0f} | {grad_us / k_grad:.2f} |",
        f"| ratio | {r['wall_s']['grad'] / r['wall_s']['forward']:.2f}x | | {k_grad / k_fwd:.2f}x | |",
        "",
        "Loops of value_and_grad (kernels = fusions and copies of the optimised HLO, per device; "
        "executions per control step from the loops' trip counts):",
        "",
        "| pass | kernels | executions / step | kernels / step | by kind | top sources |",
        "|---|---|---|---|---|---|",
    ]
    for x in r["loops"]["grad"]:
        kinds = ", ".join(
            f"{k} {v}" for k, v in sorted(x["by_kind"].items(), key=lambda kv: -kv[1])
        )
        where = ", ".join(f"`{k}` {v}" for k, v in list(x["by_where"].items())[:5])
        lines.append(
            f"| {x['role']} | {x['kernels']} | {x['executions_per_step']:.2f} | "
            f"{x['kernels_per_step']:.0f} | {kinds} | {where} |"
        )
    lines += [
        "",
        "The forward objective's loops, for comparison:",
        "",
        "| pass | kernels | executions / step | kernels / step | by kind |",
        "|---|---|---|---|---|",
    ]
    for x in r["loops"]["forward"]:
        kinds = ", ".join(
            f"{k} {v}" for k, v in sorted(x["by_kind"].items(), key=lambda kv: -kv[1])
        )
        lines.append(
            f"| {x['role']} | {x['kernels']} | {x['executions_per_step']:.2f} | "
            f"{x['kernels_per_step']:.0f} | {kinds} |"
        )
    return "\n".join(lines) + "\n"


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=1000, help="plants (split over all CPU devices)")
    ap.add_argument(
        "--T",
        type=float,
        default=10.0,
        help=f"horizon [s]; a multiple of {CHECKPOINT_EVERY} control samples of 1 ms",
    )
    ap.add_argument("--out", default=os.path.join(ROOT, "reports", "profile_gradient.md"))
    ap.add_argument("--json", default=None, help="also write the numbers as JSON here")
    args = ap.parse_args()
    if args.n < 1:
        ap.error(f"--n: at least 1 plant, got {args.n}")
    samples = round(args.T / 1e-3)
    if (
        samples < CHECKPOINT_EVERY
        or samples % CHECKPOINT_EVERY
        or abs(samples * 1e-3 - args.T) > 1e-9
    ):
        ap.error(f"--T: a positive multiple of {CHECKPOINT_EVERY * 1e-3:g} s, got {args.T}")
    # one CPU device per core, as the tuner runs
    rerun_with_xla_flags(__file__, f"--xla_force_host_platform_device_count={os.cpu_count()}")
    r = profile(args.n, args.T)
    write_report(render(r), r, args.out, args.json)


if __name__ == "__main__":
    main()
