"""Where a control step's time goes: a kernel profile of the standard workload (issue 5).

Runs the standard workload of ``throughput.py`` (equivalent law, attitude reference, dt = 1 ms,
m and k1..k6 scaled by U(0.7, 1.3), indices online) for a short horizon under
``jax.profiler`` with XLA's per-kernel trace events (``--xla_cpu_enable_xprof_traceme``), and
matches every kernel to its fused computation in the optimised HLO of the same compiled
rollout. Reports, per control step and device: kernels, HLO operations, kernel time, split

* by what the kernel computes: ``trig`` (holds a sine/cosine: the Cody-Waite reduction of
  ``trig.sincos`` or an XLA sine), ``sqrt``, ``compare/select`` (holds a comparison:
  accumulators of chattering and peaks, failure checks, the frozen state of a diverged
  variant), ``arithmetic`` (the rest), ``copy``, ``other``;
* by where it comes from: the jaxquad function most of the fused operations were written in
  (read from the HLO's stack frames; ``fusion.once`` itself is skipped).

    python benchmarks/profile_step.py                          # N = 10,016, T = 0.5 s
    python benchmarks/profile_step.py --n 2000 --T 0.2 --out /tmp/profile.md

N is rounded up to a multiple of 16 rows per device (``simulate_batch`` pads to that anyway,
so the profiled executable is the one the benchmark runs) and must fit one chunk.
The profile is of one warm call (compilation excluded); the trace adds ~5 % overhead.
"""

from __future__ import annotations

import argparse
import collections
import glob
import gzip
import json
import os
import re
import statistics
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


# ----------------------------------------------------------------------------- HLO parsing


def _table(text: str, name: str) -> dict[int, str]:
    """One of the optimised HLO's trailing tables (FileNames, FunctionNames, ...): id -> text."""
    m = re.search(r"\n" + name + r"\n(.*?)\n(?:\n|$)", text, re.S)
    if not m:
        return {}
    rows = (line.split(" ", 1) for line in m.group(1).split("\n") if line.strip())
    return {int(i): rest for i, rest in rows}


def _fields(entry: str) -> dict[str, str]:
    return dict(kv.split("=", 1) for kv in entry.strip("{}").split())


def _frame_namer(text: str):
    """stack_frame_id -> "module.function" where the operation was written: the innermost
    frame, except that a private helper (``trig._horner``) is charged to the function of the
    same module that called it (``trig.sincos``), unless that caller is a closure."""
    files, functions = _table(text, "FileNames"), _table(text, "FunctionNames")
    locations, frames = _table(text, "FileLocations"), _table(text, "StackFrames")

    def own(frame_id: int) -> tuple[str, str]:
        loc = _fields(locations[int(_fields(frames[frame_id])["file_location_id"])])
        module = os.path.splitext(os.path.basename(files[int(loc["file_name_id"])].strip('"')))[0]
        return module, functions[int(loc["function_name_id"])].strip(chr(34))

    def parent(frame_id: int) -> int | None:
        # (the text dump prints a frame's parent as its id + 1: checked on jax 0.10.1, where
        # every decoded parent is an earlier frame; anything else stops the walk, so a
        # changed convention falls back to the innermost frame instead of a wrong caller)
        p = int(_fields(frames[frame_id])["parent_frame_id"]) - 1
        return p if p in frames and p < frame_id else None

    def name(frame_id: int) -> str | None:
        if frame_id not in frames:
            return None
        module, function = own(frame_id)
        seen = {frame_id}
        while function.startswith("_") and "<locals>" not in function:
            up = parent(frame_id)
            if up is None or up in seen:
                break
            up_module, up_function = own(up)
            if up_module != module or "<locals>" in up_function:
                break
            frame_id, function = up, up_function
            seen.add(up)
        return f"{module}.{function}"

    return name


def _computations(text: str) -> dict[str, list[str]]:
    """Computation name -> its instruction lines."""
    comps = {}
    for m in re.finditer(r"\n(?:ENTRY )?%([\w.\-]+) [^\n]*\{\n(.*?)\n\}", text, re.S):
        comps[m.group(1)] = [line for line in m.group(2).split("\n") if " = " in line]
    return comps


def _kind(body: list[str]) -> str:
    """Class of a fused computation by the elementwise (non-scalar) operations it holds; a
    scalar sine of the reference time, computed once per kernel, does not count."""

    def has(*ops):
        pattern = r"= \w+\[\d[^\]]*\]\S* (" + "|".join(ops) + r")\("
        return any(re.search(pattern, line) for line in body)

    if has("round-nearest-even", "sine", "cosine"):
        return "trig"
    if has("sqrt", "rsqrt"):
        return "sqrt"
    if has("compare"):
        return "compare/select"
    return "arithmetic"


def kernel_table(text: str) -> dict[str, dict]:
    """Instruction name -> {"kind", "where", "ops"} for every fusion and copy of the module."""
    comps, frame = _computations(text), _frame_namer(text)
    table = {}
    for body in comps.values():
        for line in body:
            m = re.match(r"\s*(?:ROOT )?%([\w.\-]+) = \S+ (fusion|copy)\(", line)
            if not m:
                continue
            name, op = m.groups()
            if op == "copy":
                table[name] = {"kind": "copy", "where": "(copy insertion)", "ops": 1}
                continue
            called = re.search(r"calls=%([\w.\-]+)", line).group(1)
            inner = [ln for ln in comps.get(called, []) if " parameter(" not in ln]
            where = collections.Counter()
            for ln in inner:
                if re.search(r"= \S+ (constant|broadcast|bitcast)\(", ln):
                    continue  # no work of their own; their frames are the caller's
                sid = re.search(r"stack_frame_id=(\d+)", ln)
                who = frame(int(sid.group(1))) if sid else None
                if who and not who.startswith("fusion."):
                    where[who] += 1
            table[name] = {
                "kind": _kind(inner),
                "ops": len(inner),
                "where": where.most_common(1)[0][0] if where else "(unattributed)",
            }
    return table


# ----------------------------------------------------------------------------- profiling


def profile(n: int, T: float) -> dict:
    """Compile, run once warm under the profiler; kernel statistics per step and device."""
    sys.path.insert(0, ROOT)
    sys.path.insert(0, HERE)
    import jax
    import numpy as np
    from throughput import standard_overrides

    from jaxquad import Settings, simulate_batch
    from jaxquad.physics.params import Params
    from jaxquad.sim import batch
    from jaxquad.sweep.devices import batch_sharding

    sharding, ndev = batch_sharding(None)
    most = batch.CHUNK_PER_DEVICE * ndev
    if n > most:
        raise SystemExit(f"--n: at most {most} variants (one chunk), got {n}")
    n = batch.chunk_size(n, ndev, most)  # the padded size simulate_batch runs
    overrides = standard_overrides(n)
    settings = Settings(T=T, dt=1e-3)

    def run():
        return jax.block_until_ready(
            simulate_batch(overrides, settings=settings, sharding=sharding)
        )

    run()
    t0 = time.perf_counter()
    run()
    wall = time.perf_counter() - t0
    # the optimised HLO of the executable just run (same arguments: same shapes, same sharding)
    base = batch.cast(Params(), settings)
    ov = jax.device_put(batch.cast(overrides, settings), sharding)
    index = jax.device_put(np.arange(n, dtype=np.uint32), sharding)
    hlo = batch._batched.lower(base, ov, settings, jax.random.PRNGKey(0), index).compile().as_text()
    kernels = kernel_table(hlo)

    out = tempfile.mkdtemp(prefix="jaxquad-profile-")
    jax.profiler.start_trace(out, create_perfetto_trace=True)
    t0 = time.perf_counter()
    run()
    traced_wall = time.perf_counter() - t0
    jax.profiler.stop_trace()
    trace = sorted(
        glob.glob(os.path.join(out, "**", "*.trace.json.gz"), recursive=True), key=os.path.getmtime
    )[-1]
    events = [e for e in json.load(gzip.open(trace))["traceEvents"] if e.get("ph") == "X"]

    steps = settings.n_ctrl
    durations = collections.defaultdict(list)
    for e in events:
        if e["name"] in kernels:
            durations[e["name"]].append(e["dur"])
    # a kernel's time = calls x its median duration: on a shared machine a few calls are
    # pre-empted for milliseconds, and a sum would hand those to whichever kernel was running
    per = {
        name: {"calls": len(d), "us": len(d) * statistics.median(d)}
        for name, d in durations.items()
    }
    # ("end: <kernel>" events mark a kernel's completion; they carry no time of their own)
    unmatched = sum(
        1
        for e in events
        if e["name"] not in kernels and "fusion" in e["name"] and not e["name"].startswith("end: ")
    )
    scale = 1.0 / (steps * ndev)  # per step and device

    def group(key):
        rows = collections.defaultdict(lambda: {"kernels": 0.0, "ops": 0.0, "us": 0.0})
        for name, p in per.items():
            k = kernels[name]
            r = rows[k[key]]
            r["kernels"] += p["calls"] * scale
            r["ops"] += p["calls"] * k["ops"] * scale
            r["us"] += p["us"] * scale
        # rows that round to nothing per step run outside the time loop (set-up, final indices)
        return {
            k: v
            for k, v in sorted(rows.items(), key=lambda kv: -kv[1]["us"])
            if v["kernels"] >= 0.5
        }

    top = sorted(per.items(), key=lambda kv: -kv[1]["us"])[:15]
    return {
        "N": n,
        "T": T,
        "steps": steps,
        "devices": ndev,
        "wall_s": wall,
        "traced_wall_s": traced_wall,
        "rate": n * steps / wall,
        "unmatched_fusion_events": unmatched,
        "by_kind": group("kind"),
        "by_where": group("where"),
        "top": [
            {
                "kernel": name,
                **kernels[name],
                "us_per_call": p["us"] / p["calls"],
                "calls_per_step": p["calls"] * scale,
            }
            for name, p in top
        ],
        "machine": _machine(),
    }


def _machine() -> str:
    import platform

    import jax

    return (
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python "
        f"{platform.python_version()}, jax {jax.__version__}"
    )


def render(r: dict) -> str:
    total = sum(v["us"] for v in r["by_kind"].values())
    wall_step = r["wall_s"] / r["steps"] * 1e6
    lines = [
        "# Kernel profile of one control step (standard workload)",
        "",
        f"`python benchmarks/profile_step.py --n {r['N']} --T {r['T']}` on {r['machine']}.",
        f"N = {r['N']:,} variants over {r['devices']} devices ({r['N'] // r['devices']:,} each), "
        f"{r['steps']:,} steps: {r['rate']:.3g} variant-steps/s without the profiler "
        f"({wall_step:.0f} us per step), {r['traced_wall_s'] / r['wall_s']:.2f}x that under it.",
        f"Kernel time per step and device under the profiler: {total:.0f} us (tracing inflates the "
        "times; read the shares; each kernel counted at its median duration). Outside the loop (set-up, "
        "final indices) rounds to nothing.",
        "",
        "Per control step and device: kernels launched, HLO operations inside them (each over the "
        "device's variants), kernel time.",
        "",
        "## By what the kernel computes",
        "",
        "| kind | kernels / step | fused ops / step | us / step | share |",
        "|---|---|---|---|---|",
    ]
    for k, v in r["by_kind"].items():
        lines.append(
            f"| {k} | {v['kernels']:.0f} | {v['ops']:.0f} | {v['us']:.1f} | {100 * v['us'] / total:.0f} % |"
        )
    lines += [
        "",
        "## By where the fused operations were written",
        "",
        "| function | kernels / step | fused ops / step | us / step | share |",
        "|---|---|---|---|---|",
    ]
    for k, v in r["by_where"].items():
        lines.append(
            f"| `{k}` | {v['kernels']:.0f} | {v['ops']:.0f} | {v['us']:.1f} | {100 * v['us'] / total:.0f} % |"
        )
    lines += [
        "",
        "## The 15 costliest kernels",
        "",
        "| kernel | kind | function | ops | us / call |",
        "|---|---|---|---|---|",
    ]
    for t in r["top"]:
        lines.append(
            f"| `{t['kernel']}` | {t['kind']} | `{t['where']}` | {t['ops']} | {t['us_per_call']:.2f} |"
        )
    if r["unmatched_fusion_events"]:
        lines += [
            "",
            f"({r['unmatched_fusion_events']} fusion events did not match the HLO and are left out.)",
        ]
    return "\n".join(lines) + "\n"


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=10_000, help="variants (rounded up to 16 per device)")
    ap.add_argument("--T", type=float, default=0.5, help="horizon [s] (dt = 1 ms)")
    ap.add_argument("--out", default=os.path.join(ROOT, "reports", "profile.md"))
    ap.add_argument("--json", default=None, help="also write the numbers as JSON here")
    args = ap.parse_args()
    if args.n < 1 or args.T <= 0:
        ap.error("--n must be >= 1 and --T > 0")
    rerun_with_xla_flags(
        __file__,
        "--xla_cpu_enable_xprof_traceme=true",
        f"--xla_force_host_platform_device_count={os.cpu_count()}",
    )
    r = profile(args.n, args.T)
    write_report(render(r), r, args.out, args.json)


def rerun_with_xla_flags(script: str, *flags: str) -> None:
    """Re-execute ``script`` with ``flags`` added to XLA_FLAGS unless the first is there
    already: XLA reads its flags once, when jax starts."""
    current = os.environ.get("XLA_FLAGS", "")
    if flags[0].split("=")[0] in current:
        return
    os.environ["XLA_FLAGS"] = " ".join([current, *flags]).strip()
    os.execv(sys.executable, [sys.executable, os.path.abspath(script), *sys.argv[1:]])


def write_report(text: str, numbers: dict, out: str, json_path: str | None) -> None:
    """The markdown report to ``out`` (and the numbers as JSON to ``json_path``), echoed."""
    with open(out, "w") as fh:
        fh.write(text)
    if json_path:
        with open(json_path, "w") as fh:
            json.dump(numbers, fh, indent=1)
    print(text)


if __name__ == "__main__":
    main()
