"""Why a variant failed: one enumeration of failure reasons, used by results, tables and JSON,
and the failure status the closed loop carries (:class:`Status`, :func:`fail`).

A failed variant carries two integers: its reason code (:class:`Reason`) and, for
``Reason.NON_FINITE``, a bit mask of what went non-finite (bit i: state component i in the
order of :class:`~jaxquad.physics.state.State`; bit 12: an accumulated index overflowed). The mask
exists so that the report can say *which* quantity blew up, while the frozen state itself
stays the last finite one.
"""

from __future__ import annotations

import enum
from typing import Any, NamedTuple

import jax.numpy as jnp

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


# ----------------------------------------------------------------------------- in the loop
class Status(NamedTuple):
    """A variant's failure state in the scan carry: flag, time [s] (NaN while alive), reason
    code (:class:`Reason`) and, under ``Settings.guard_nonfinite``, the non-finite mask (None
    otherwise: the unguarded carry does not hold it, so its compiled loop, and the tuner's
    gradient through it, are those of a carry without it)."""

    diverged: Any
    t_diverged: Any
    reason: Any
    nonfinite: Any = None


def alive_status(dtype, guarded: bool) -> Status:
    """The status of a variant that has not failed."""
    return Status(
        jnp.asarray(False),
        jnp.asarray(jnp.nan, dtype),
        jnp.asarray(0, jnp.int32),
        jnp.asarray(0, jnp.int32) if guarded else None,
    )


def state_violation(s: State, max_distance):
    """Reason code of SPEC 8 for state s (0: fine): non-finite, angle bound, distance."""
    finite = jnp.isfinite(jnp.asarray(0.0, s.x.dtype) + sum(s))  # NaN/inf anywhere
    angle = (jnp.abs(s.phi) >= jnp.pi / 2) | (jnp.abs(s.theta) >= jnp.pi / 2)
    far = s.x * s.x + s.y * s.y + s.z * s.z > max_distance * max_distance
    return jnp.where(
        ~finite,
        int(Reason.NON_FINITE),
        jnp.where(angle, int(Reason.ANGLE_BOUND), jnp.where(far, int(Reason.DISTANCE), 0)),
    )


def fail(status: Status, fails, t, reason, mask=None) -> Status:
    """Mark a variant failed at time t with ``reason`` (and non-finite ``mask``) where ``fails``
    holds and it has not failed before: the first failure is the one reported."""
    fails = fails & ~status.diverged
    nonfinite = status.nonfinite
    if mask is not None:
        nonfinite = jnp.where(fails, mask, nonfinite).astype(jnp.int32)
    return Status(
        status.diverged | fails,
        jnp.where(fails, t, status.t_diverged),
        jnp.where(fails, reason, status.reason).astype(jnp.int32),
        nonfinite,
    )


def nonfinite_mask(s: State):
    """Bit i set where state component i is NaN or inf; only the index bit (12) when none is
    (then an index sum overflowed)."""
    mask = sum(jnp.where(jnp.isfinite(v), 0, 1 << i) for i, v in enumerate(s))
    return jnp.where(mask == 0, 1 << INDEX_OVERFLOW_BIT, mask).astype(jnp.int32)
