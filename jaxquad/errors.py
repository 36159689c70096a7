"""The one exception type users see for bad input.

Every check in jaxquad that rejects a value raises :class:`ConfigError` with a message that
names the field, the offending value and the allowed range, so that the CLI can print it on
one line and a notebook user can read it without a traceback into JAX internals.
"""

from __future__ import annotations


class ConfigError(ValueError):
    """Bad parameter, setting, key or spec entry, detected before anything is compiled.

    Attributes:
        field: dotted name of the offending field (``"plant.m"``, ``"settings.dt"``).
    """

    def __init__(self, field: str, message: str):
        self.field = field
        super().__init__(f"{field}: {message}")
