"""Every reference by name: the one table that settings, specs and the CLI read.

Angle references (:mod:`jaxquad.references.angles`) give the four channels directly; position
references (:mod:`jaxquad.references.paths`) are flown through the outer loop
(:mod:`jaxquad.references.position`). A new reference is a function in one of those modules
and its entry in that module's table.
"""

from __future__ import annotations

from jaxquad.references import angles, paths
from jaxquad.references.angles import AngleReferences
from jaxquad.references.position import PositionReferences

ANGLE_REFERENCES = tuple(angles.REFERENCES)
POSITION_REFERENCES = tuple(paths.POSITION_REFERENCES)
REFERENCES = ANGLE_REFERENCES + POSITION_REFERENCES


def make_references(settings):
    """The reference strategy of a run (static: built from its settings)."""
    if settings.reference in POSITION_REFERENCES:
        return PositionReferences(
            settings.reference,
            settings.yaw,
            settings.start,
            settings.max_position_error,
            settings.position_tolerance,
            settings.dt,
            settings.recovery_band,
            settings.outer,
            settings.rotor_limit,
        )
    return AngleReferences(settings.reference, settings.dt)


#: The ``ref.*`` leaves each reference reads (the others are not read by any reference).
REFERENCE_LEAVES = {
    "hover": ("z",),
    "step": ("z", "phi", "theta", "psi"),
    "hold": ("x", "y", "z", "psi"),
    "oblique-helix-v": ("v",),
    "waypoints": ("wp0", "wp1", "wp2", "wp3", "leg_T"),
}


def check_reference_keys(keys, settings, outer_loops=None) -> None:
    """Refuse keys the run's reference would silently ignore: a ``ref.*`` leaf the reference
    does not read, an ``outer.*`` gain without a position reference (no outer loop), and an
    ``outer.*`` gain that none of the flown outer loops reads (``outer_loops``: default the
    settings' own; a study with a ``settings.outer`` axis passes every loop on it).

    Raises:
        ConfigError naming the key and what the reference reads.
    """
    from jaxquad.errors import ConfigError

    reads = REFERENCE_LEAVES.get(settings.reference, ())
    for key in keys:
        group, _, rest = key.partition(".")
        if group == "ref" and rest.split(".")[0] not in reads:
            allowed = ", ".join(f"ref.{r}" for r in reads) or "no ref.* keys"
            raise ConfigError(
                key, f"not read by reference {settings.reference!r} (it reads: {allowed})"
            )
        if group == "outer" and settings.reference not in POSITION_REFERENCES:
            raise ConfigError(
                key,
                f"not read by reference {settings.reference!r}: the outer loop flies only "
                f"position references ({', '.join(POSITION_REFERENCES)})",
            )
        if group == "outer":
            _check_outer_gain(key, rest, list(outer_loops or [settings.outer]))


def _check_outer_gain(key: str, name: str, loops: list[str]) -> None:
    """Refuse an outer-loop gain that none of ``loops`` reads (:data:`OUTER_LOOPS`)."""
    from jaxquad.errors import ConfigError
    from jaxquad.references.outer_loop import COMMON_GAINS, OUTER_LOOPS

    if name in COMMON_GAINS or any(name in OUTER_LOOPS[loop] for loop in loops):
        return
    reads = sorted({g for loop in loops for g in OUTER_LOOPS[loop]} | set(COMMON_GAINS))
    readers = [loop for loop, gains in OUTER_LOOPS.items() if name in gains]
    raise ConfigError(
        key,
        f"not read by the outer loop {' or '.join(map(repr, loops))} (read by "
        f"{', '.join(readers) or 'none'}; it reads: {', '.join(f'outer.{g}' for g in reads)})",
    )
