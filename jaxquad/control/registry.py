"""Every controller by name: the one table that settings, specs and the CLI read.

A new controller: a module in this package implementing :mod:`jaxquad.control.base`'s
interface, and one entry here.
"""

from __future__ import annotations

from jaxquad.control.equivalent import EquivalentSuperTwisting
from jaxquad.control.paper import PaperSuperTwisting

#: name (``Settings.law``) -> controller class (a frozen dataclass taking ``aero_moment``)
CONTROLLERS = {
    "equivalent": EquivalentSuperTwisting,
    "paper": PaperSuperTwisting,
}


def make_controller(name: str, aero_moment: str = "signed"):
    """The controller registered as ``name``, for a model with drag form ``aero_moment``."""
    return CONTROLLERS[name](aero_moment=aero_moment)
