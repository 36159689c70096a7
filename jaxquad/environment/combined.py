"""Several environments at once (wind and the constant + sinusoid disturbance)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from jaxquad.environment.base import Wrench, air_velocity


@dataclass(frozen=True)
class Combined:
    """Several environments at once: their wrenches add, each keeps its own state."""

    parts: tuple[Any, ...]

    def init(self, params, key, dtype):
        return tuple(p.init(params, key, dtype) for p in self.parts)

    def update(self, state, k, t, dt, params, key):
        return tuple(p.update(s, k, t, dt, params, key) for p, s in zip(self.parts, state))

    def wrench(self, t, s, state, params) -> Wrench:
        total = None
        for part, st in zip(self.parts, state):
            w = part.wrench(t, s, st, params)
            total = w if total is None else Wrench(*(a + b for a, b in zip(total, w)))
        return total

    def air(self, state):
        """The air's velocity of the first part that moves air (None: still air)."""
        for part, st in zip(self.parts, state):
            v = air_velocity(part, st)
            if v is not None:
                return v
        return None
