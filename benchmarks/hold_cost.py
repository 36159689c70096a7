"""What a position hold through each outer loop costs against the standard workload, by CPU
time in one process (robust to a shared machine's load, unlike wall time across processes).

One device, N variants, T seconds at 1 kHz: the standard workload (``throughput.py``), the
same with the wind and RotorPy's Hummingbird aerodynamics (``throughput.WIND``,
``throughput.AERO``), and that flown as a position hold with the outer loops ``pd`` and
``pid``; every program compiled first, then ``--repeats`` alternated calls of each, the
least process CPU time of each kept::

    python benchmarks/hold_cost.py [--n 2000] [--T 2] [--repeats 7]
"""

from __future__ import annotations

import argparse
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.dirname(HERE))

import numpy as np  # noqa: E402
from throughput import AERO, WIND, standard_overrides, standard_plant  # noqa: E402


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--n", type=int, default=2000)
    p.add_argument("--T", type=float, default=2.0)
    p.add_argument("--repeats", type=int, default=7)
    args = p.parse_args()
    import jax

    from jaxquad import Settings, simulate_batch

    n, T = args.n, args.T
    base = standard_overrides(n, standard_plant(n))
    windy = dict(base)
    for part in (WIND, AERO):
        windy.update({k: np.full(n, v) for k, v in part.items()})
    cases = {
        "standard": (base, Settings(T=T)),
        "wind + aerodynamics": (windy, Settings(T=T)),
        "wind + aerodynamics, hold, outer pd": (windy, Settings(T=T, reference="hold", outer="pd")),
        "wind + aerodynamics, hold, outer pid": (
            windy,
            Settings(T=T, reference="hold", outer="pid"),
        ),
    }
    for ov, s in cases.values():  # compile every program first
        jax.block_until_ready(simulate_batch(ov, settings=s))
    cpu: dict = {k: [] for k in cases}
    for _ in range(args.repeats):
        for k, (ov, s) in cases.items():
            c0 = time.process_time()
            jax.block_until_ready(simulate_batch(ov, settings=s))
            cpu[k].append(time.process_time() - c0)
    std = min(cpu["standard"])
    print(f"N = {n}, T = {T:g} s, one device, least CPU time of {args.repeats} alternated calls")
    for k, v in cpu.items():
        print(f"| {k} | {min(v):.3f} s | {std / min(v):.3f} |")


if __name__ == "__main__":
    main()
