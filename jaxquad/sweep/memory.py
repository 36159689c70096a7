"""Memory of a sweep: its tables grow with the variants (refused before anything runs when
they would not fit), the chunks do not; the peak resident memory for the report."""

from __future__ import annotations

import os

from jaxquad.errors import ConfigError
from jaxquad.spec.sweep import SweepSpec

#: Bytes per variant and column of the tables a sweep holds at once (the variant table, the
#: merged results and pandas' copy while merging): float64 columns, three copies.
_BYTES_PER_CELL = 8 * 3


#: Result columns of a variant besides the varied ones (indices, status, final errors, ...).
_RESULT_COLUMNS = 120


def study_memory(spec: SweepSpec) -> int:
    """Estimated peak bytes of the study's tables (they grow with N; the chunks do not)."""
    columns = len(spec.varied) + _RESULT_COLUMNS
    return spec.n_variants * columns * _BYTES_PER_CELL


def check_fits(spec: SweepSpec, allow_large: bool = False) -> None:
    """Refuse a study whose tables would not fit in half of this machine's memory, before
    anything runs (``allow_large`` overrides it)."""
    need = study_memory(spec)
    total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    if need > total / 2 and not allow_large:
        raise ConfigError(
            "study",
            f"{spec.n_variants:_} variants need ~{need / 2**30:.1f} GiB for their tables, more "
            f"than half of this machine's {total / 2**30:.0f} GiB; allowed: fewer variants, "
            "or --allow-large",
        )


def peak_rss_mb() -> float:
    """Peak resident memory of this process so far [MB]."""
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
