"""What the inertness analysis costs (jaxquad.sim.inert): one trace and dead-code
elimination per distinct settings, then a cache hit. Prints wall times [s] per settings.

    python benchmarks/inert_cost.py
"""

from __future__ import annotations

import time

from jaxquad import Settings
from jaxquad.sim.inert import _live, live_leaves

CASES = {
    "attitude, st-equivalent": Settings(),
    "attitude, pid": Settings(controller="pid"),
    "helix (outer loop)": Settings(reference="helix"),
    "attitude, wind + turbulence + sensing": Settings(wind=True, turbulence=True, sensing=True),
    "attitude, T = 1000 s": Settings(T=1000.0),
}


def main() -> None:
    for name, settings in CASES.items():
        t0 = time.perf_counter()
        live = live_leaves(settings)
        cold = time.perf_counter() - t0
        t0 = time.perf_counter()
        live_leaves(settings)
        warm = time.perf_counter() - t0
        print(f"{name:40s} first {cold:6.3f} s, cached {warm * 1e6:6.1f} us, {len(live)} live")
    print(_live.cache_info())


if __name__ == "__main__":
    main()
