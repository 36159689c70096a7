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
            settings.reference, settings.yaw, settings.start, settings.max_position_error
        )
    return AngleReferences(settings.reference)
