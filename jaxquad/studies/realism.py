"""The configurations of ``jaxquad report realism`` and the report's identity.

The wind study is ``sweeps/realism_wind.toml`` (mean wind x Dryden intensity x sensor
latency, a 1-cosine gust on x, Monte Carlo plants per cell), flown once per
:class:`Configuration`: airframe (:data:`AIRFRAMES`: the paper's vehicle without and with
aerodynamics, the Crazyflie preset with its own) x reference (:data:`REFERENCES`) x
controller (:data:`CONTROLLERS`), plus st-equivalent with the tuned gains of
``reports/tuning/tune_equivalent/gains.toml`` on the paper's vehicle (:data:`TUNED`), and
st-equivalent with each other outer loop of :data:`OUTER_COMPARED` (labelled
``st-equivalent-outer-pd``, ...; the others fly the default outer loop, ``Settings.outer``). Each
configuration is an ordinary sweep spec (its own folder, ``<airframe>_<reference>_<controller>``),
its outer loop written into it.

Its tables: :mod:`jaxquad.studies.realism_tables`; the rotor-fault and payload studies:
:mod:`jaxquad.studies.realism_faults`.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field

from jaxquad.errors import ConfigError
from jaxquad.physics.presets import HUMMINGBIRD, check_vehicle
from jaxquad.spec.values import read_toml
from jaxquad.studies import realism_faults

SPEC = "sweeps/realism_wind.toml"
TUNED_GAINS = "reports/tuning/tune_equivalent/gains.toml"
#: The Hummingbird's RotorPy coefficients (docs/realism.md, "Aerodynamics"), flown on the
#: paper's vehicle: the AscTec Hummingbird (0.5 kg) is the published airframe nearest it in mass.
PAPER_AERO = dict(HUMMINGBIRD.aero)
#: The references each airframe flies: a position hold (gust rejection) and the helix.
REFERENCES = ("hold", "helix")
#: The controllers each airframe and reference fly, with the preset's gains.
CONTROLLERS = ("st-equivalent", "st-implicit", "smc", "pid")
#: The label of st-equivalent with the tuned gains (paper's vehicle without aerodynamics).
TUNED = "st-equivalent-tuned"
#: The outer loops flown besides the default, on every airframe and reference, by
#: :data:`OUTER_CONTROLLER` (:mod:`jaxquad.references.outer_loop`): the comparison that says
#: what the integral loop changes against the PD loop of before, and against super-twisting.
OUTER_COMPARED = ("pd", "st")
#: The controller that flies :data:`OUTER_COMPARED`.
OUTER_CONTROLLER = "st-equivalent"
#: What joins the controller and the loop in a label (``st-equivalent-outer-pd``).
OUTER_TAG = "-outer-"


def outer_label(loop: str) -> str:
    """The controller label of :data:`OUTER_CONTROLLER` flown with the outer loop ``loop``."""
    return f"{OUTER_CONTROLLER}{OUTER_TAG}{loop}"


def split_label(label: str) -> tuple[str, str | None]:
    """(controller, outer loop or None for the default) of a configuration's label."""
    controller, _, loop = label.partition(OUTER_TAG)
    return ("st-equivalent" if controller == TUNED else controller), (loop or None)


@dataclass(frozen=True)
class Airframe:
    """A vehicle as the study flies it.

    Attributes:
        name: the folders' prefix (``paper``, ``paper-aero``, ``crazyflie``).
        vehicle: the preset (:mod:`jaxquad.physics.presets`).
        aero: ``aero.*`` keys added to the spec's ``[fixed]`` (the preset's own apply otherwise).
    """

    name: str
    vehicle: str
    aero: Mapping[str, float] = field(default_factory=dict)

    @property
    def has_aero(self) -> bool:
        """Whether the flights have an aerodynamic wrench (the preset's or :attr:`aero`)."""
        preset = {k: v for k, v in check_vehicle(self.vehicle).values().items() if "aero." in k}
        return any(v != 0 for v in {**preset, **self.aero}.values())


AIRFRAMES = (
    Airframe("paper", "paper"),
    Airframe("paper-aero", "paper", PAPER_AERO),
    Airframe("crazyflie", "crazyflie"),
)


@dataclass(frozen=True)
class Configuration:
    """One sweep of the wind study: its airframe, reference, controller label (a controller's
    name, or :data:`TUNED`) and the spec's TOML mapping (``raw``, for
    :func:`jaxquad.spec.sweep.parse_spec`)."""

    airframe: Airframe
    reference: str
    controller: str
    raw: dict = field(compare=False)

    @property
    def name(self) -> str:
        """The sweep's name and folder."""
        return self.raw["name"]

    def labels(self) -> dict:
        """The table columns that name the configuration (``vehicle``, ``aero``,
        ``reference``, ``controller``)."""
        return {
            "vehicle": self.airframe.vehicle,
            "aero": self.airframe.has_aero,
            "reference": self.reference,
            "controller": self.controller,
            "outer": self.raw.get("outer", ""),
        }


def _configuration(raw: dict, airframe: Airframe, reference: str, controller: str, **extra):
    from jaxquad.references.registry import POSITION_REFERENCES
    from jaxquad.sim.settings import Settings

    fixed = {**raw.get("fixed", {}), **airframe.aero}
    name, loop = split_label(controller)
    if reference in POSITION_REFERENCES:  # written: the default is part of what ran
        extra["outer"] = loop or raw.get("outer", Settings.outer)
    spec = dict(
        raw,
        vehicle=airframe.vehicle,
        reference=reference,
        controller=name,
        name=f"{airframe.name}_{reference}_{controller}",
        fixed=fixed,
        **extra,
    )
    return Configuration(airframe, reference, controller, spec)


#: The grid axes the report's tables are over (canonical keys, as the spec writes them).
WIND_AXES = ("wind.mean.x", "wind.turbulence.w20", "sensor.latency")


def check_wind_axes(raw: dict, spec_path: str) -> None:
    """Refuse a wind spec without the report's three grid axes, before anything flies."""
    grid = raw.get("grid") if isinstance(raw.get("grid"), dict) else {}
    missing = [k for k in WIND_AXES if k not in grid]
    if missing:
        raise ConfigError(
            f"{spec_path}: [grid]",
            f"the realism report's tables are over {', '.join(WIND_AXES)}; missing: "
            f"{', '.join(missing)}",
        )


def configurations(spec_path: str = SPEC, tuned_gains: str | None = TUNED_GAINS) -> list:
    """Every :class:`Configuration` of the wind study, in the report's order (airframe,
    reference, controller); the tuned gains only where ``tuned_gains`` exists."""
    raw = read_toml(spec_path)
    check_wind_axes(raw, spec_path)
    runs = []
    for airframe in AIRFRAMES:
        for reference in REFERENCES:
            for controller in CONTROLLERS:
                runs.append(_configuration(raw, airframe, reference, controller))
            for loop in OUTER_COMPARED:
                runs.append(_configuration(raw, airframe, reference, outer_label(loop)))
            if airframe.name == "paper" and tuned_gains and os.path.exists(tuned_gains):
                rel = os.path.relpath(tuned_gains, os.path.dirname(os.path.abspath(spec_path)))
                runs.append(_configuration(raw, airframe, reference, TUNED, gains_file=rel))
    return runs


def realism_identity(spec_path: str = SPEC, tuned_gains: str | None = None) -> dict:
    """What the report's run is: the wind spec's content and every configuration made of it,
    the tuned gains file's content, the values every preset it flies sets (their leaves
    that differ from the defaults), the fault and payload studies' inputs, jaxquad's version."""
    from jaxquad.physics.param_keys import changed_leaves
    from jaxquad.physics.presets import vehicle_params
    from jaxquad.store.manifest import digest, file_sha256
    from jaxquad.store.provenance import package_version

    gains = TUNED_GAINS if tuned_gains is None else tuned_gains
    runs = configurations(spec_path, gains)
    vehicles = sorted({c.airframe.vehicle for c in runs} | set(realism_faults.VEHICLES))
    presets = {v: changed_leaves(vehicle_params(v)) for v in vehicles}
    return {
        "spec": "realism",
        "spec_path": spec_path,
        "tuned_gains": gains,
        "spec_sha256": digest(
            read_toml(spec_path),
            file_sha256(gains),
            [c.raw for c in runs],
            presets,
            realism_faults.inputs(),
        ),
        "jaxquad": package_version("jaxquad"),
    }
