"""Why a variant failed: one enumeration of failure reasons, used by results, tables and JSON.

A failed variant carries two integers: its reason code (:class:`Reason`) and, for
``Reason.NON_FINITE``, a bit mask of what went non-finite (bit i: state component i in the
order of :class:`~jaxquad.physics.state.State`; bit 12: an accumulated index overflowed). The mask
exists so that the report can say *which* quantity blew up, while the frozen state itself
stays the last finite one.
"""

from __future__ import annotations

import enum

from jaxquad.physics.state import State


class Reason(enum.IntEnum):
    """Failure codes of SPEC 8 (and the position bound), with a table label and a message."""

    NONE = 0
    NON_FINITE = 1
    ANGLE_BOUND = 2
    DISTANCE = 3
    POSITION_ERROR = 4

    @property
    def label(self) -> str:
        """Short label for the ``reason`` column of a table (``"angle-bound"``)."""
        return _LABELS[self]

    @property
    def message(self) -> str:
        """One-phrase explanation (``"angle bound |phi| or |theta| >= pi/2"``)."""
        return _MESSAGES[self]


_LABELS = {
    Reason.NONE: "none",
    Reason.NON_FINITE: "non-finite",
    Reason.ANGLE_BOUND: "angle-bound",
    Reason.DISTANCE: "distance",
    Reason.POSITION_ERROR: "position-error",
}
_MESSAGES = {
    Reason.NONE: "none",
    Reason.NON_FINITE: "non-finite state",
    Reason.ANGLE_BOUND: "angle bound |phi| or |theta| >= pi/2",
    Reason.DISTANCE: "distance from origin above bound",
    Reason.POSITION_ERROR: "position error above bound",
}

#: Bit of the non-finite mask that marks an overflowing index sum (bits 0..11: the state).
INDEX_OVERFLOW_BIT = len(State._fields)


def nonfinite_names(mask: int) -> list[str]:
    """Names of the quantities set in a non-finite mask (``["z", "dz"]``, ``["indices"]``)."""
    names = [name for i, name in enumerate(State._fields) if mask >> i & 1]
    if mask >> INDEX_OVERFLOW_BIT & 1:
        names.append("indices")
    return names


def label(code: int, mask: int = 0) -> str:
    """Table label of a failure: ``"angle-bound"``, or ``"non-finite: z, dz"``."""
    reason = Reason(int(code))
    names = nonfinite_names(int(mask)) if reason is Reason.NON_FINITE else []
    return reason.label + (f": {', '.join(names)}" if names else "")


def message(code: int, mask: int = 0) -> str:
    """Readable message of a failure: ``"non-finite state (z, dz)"``."""
    reason = Reason(int(code))
    names = nonfinite_names(int(mask)) if reason is Reason.NON_FINITE else []
    return reason.message + (f" ({', '.join(names)})" if names else "")


#: code -> message, for code that wants a mapping.
REASONS = {int(r): r.message for r in Reason}
