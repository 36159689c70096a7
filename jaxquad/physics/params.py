"""The parameter tree: every physical quantity and gain is a leaf.

Leaves can be swept by ``vmap`` (give a leaf shape ``(N,)``) and differentiated. The tree::

    Params
      plant  : Plant         the true vehicle (Table II, its rotor layout) plus actuator knobs
                             (w_max, tau_motor)
      model  : Model         the nominal vehicle the controller was designed with (Table II)
      gains  : Gains         per channel z, phi, theta, psi: ChannelGains(lam, alpha, c, u_max)
      ref    : RefParams     set-points of the ``hover`` and ``step`` references
      init   : State         initial state (zeros: level, at rest at z = 0)
      disturbance: Disturbance  external forces/torques, constant + sinusoid (zero)
      noise  : State         std of Gaussian noise on each measured state component (zero)
      outer  : OuterGains    the outer position loop of position references
      wind   : Wind          mean wind, Dryden turbulence and 1-cosine gusts (still air)
      sensor : Sensors       per channel: latency, sample period, bias, quantisation (ideal)
      fault  : RotorFault    one rotor's thrust to a fraction from a time on (none)
      payload: Payload       a mass and inertia step at a time, unknown to the model (none)
      aero   : Aero          aerodynamic coefficients of the airspeed (RotorPy's lumped
                             model: parasitic, rotor and induced drag, flapping; zero: off)
      eps    : float         width of the smooth surrogate law (SPEC 6), used only when
                             ``Settings.smooth`` is on (tuning), never for reported results

This module assembles the tree and checks it (:func:`validate`). The vehicle is
:mod:`jaxquad.physics.vehicle`; the gains, references and outer loop are here. The optional
parts (disturbance, noise, wind, sensor, fault, payload, aero) are plug-ins' parameters: each lives
beside its plug-in with its ranges, its keys' descriptions and what "used" means
(a :class:`~jaxquad.physics.param_base.Part`), and :data:`PARTS` lists them once for
:func:`validate`, :mod:`jaxquad.sim.features` and :mod:`jaxquad.physics.keys`.

Dotted keys (:mod:`jaxquad.physics.param_keys`) address leaves the same way everywhere (CLI
``--set``, sweep specs): ``plant.m``, ``model.k1``, ``gains.z.lambda`` (alias of
``gains.z.lam``), ``gains.psi.c``, ``gains.z.u_max``, ``plant.w_max``, ``init.phi``, ``ref.z``,
``disturbance.fz.amp``, ``disturbance.tx.freq``, ``noise.phi``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import jax
import numpy as np

from jaxquad.environment.disturbance_params import DISTURBANCE, Disturbance
from jaxquad.environment.wind_params import WIND, Wind
from jaxquad.errors import ConfigError
from jaxquad.physics.actuation_params import FAULT, PAYLOAD, Payload, RotorFault
from jaxquad.physics.aero_params import AERO, Aero
from jaxquad.physics.frame import ALLOWED as FRAME_VALUES
from jaxquad.physics.frame import PLUS, X
from jaxquad.physics.param_base import (
    FINITE,
    NON_NEGATIVE,
    POSITIVE,
    Part,
    Range,
    dotted,
    positive,
    public_name,
    pytree,
)
from jaxquad.physics.state import State
from jaxquad.physics.vehicle import Model, Plant
from jaxquad.sensing.sensor_params import NOISE, SENSOR, Sensors


@pytree
@dataclass(frozen=True)
class ChannelGains:
    """Gains of one channel, for every controller (SPEC 6, Table I; docs/controllers.md).

    Each controller reads its own subset (:data:`jaxquad.control.registry.CONTROLLERS`, its
    ``GAINS``); setting a gain the chosen controller does not read is refused.

    Attributes:
        lam: super-twisting proportional gain lambda (on |sigma|^(1/2)); the initial adaptive
            gain of ``st-adaptive``. Key ``lambda`` is an alias.
        alpha: super-twisting integral gain.
        c: sliding-surface slope [1/s] (sigma = c e + de).
        u_max: limit of the law's output v: U_M of Levant's saturation logic (super-twisting),
            the conditioned ``st-implicit``, the output limit with anti-windup of ``pid``;
            ``inf`` (default) disables it.
        K: switching gain of ``smc``/``smc-sat`` (v = -K sign(sigma)).
        width: boundary-layer width of ``smc-sat`` (units of sigma).
        kp [1/s^2], ki [1/s^3], kd [1/s]: ``pid`` gains on e, its integral and its rate.
        tau_d: ``pid`` derivative-filter time constant [s] (0: no filter).
        omega, gamma, mu, lam_min, epsilon, beta0: ``st-adaptive`` (Shtessel, Taleb & Plestan
            2012): adaptation rate omega [1/s^(1/2)... see docs], gamma, the boundary mu of the
            sliding set |sigma| <= mu, the floor lam_min of the adaptive gain, and
            beta = 2 epsilon lam + beta0 (integral gain tied to the adaptive one).
    Units: under ``st-paper`` lam, alpha act in the input's units (N or N m); every other
    controller acts on the normalised loop (units of dsigma), through the model's equivalent
    control.
    """

    lam: Any
    alpha: Any
    c: Any = 3.0
    u_max: Any = math.inf
    K: Any = 10.0
    width: Any = 0.05
    kp: Any = 300.0
    ki: Any = 1000.0
    kd: Any = 30.0
    tau_d: Any = 0.002
    omega: Any = 20.0
    gamma: Any = 2.0
    mu: Any = 0.01
    lam_min: Any = 0.1
    epsilon: Any = 1.0
    beta0: Any = 2.0


@pytree
@dataclass(frozen=True)
class Gains:
    """Per-channel gains; defaults are Table I: z (60, 1), phi, theta (15, 5), psi (5, 1)."""

    z: ChannelGains = field(default_factory=lambda: ChannelGains(60.0, 1.0))
    phi: ChannelGains = field(default_factory=lambda: ChannelGains(15.0, 5.0))
    theta: ChannelGains = field(default_factory=lambda: ChannelGains(15.0, 5.0))
    psi: ChannelGains = field(default_factory=lambda: ChannelGains(5.0, 1.0))


class Point(NamedTuple):
    """A waypoint [m]."""

    x: Any = 0.0
    y: Any = 0.0
    z: Any = 0.0


@pytree
@dataclass(frozen=True)
class RefParams:
    """Reference leaves. ``step``: constant set-points z [m], phi, theta, psi [rad] (``hover``
    uses z only). ``hold``: the held position x, y, z [m] and heading psi [rad].
    ``oblique-helix-v``: drift speed v [m/s]. ``waypoints``: wp0..wp3 [m] and the duration of
    each leg leg_T [s]."""

    x: Any = 0.0
    y: Any = 0.0
    z: Any = 1.0
    phi: Any = 0.1
    theta: Any = 0.1
    psi: Any = 0.1
    v: Any = 1.0
    wp0: Point = field(default_factory=lambda: Point(0.0, 0.0, 1.0))
    wp1: Point = field(default_factory=lambda: Point(3.0, 0.0, 2.0))
    wp2: Point = field(default_factory=lambda: Point(3.0, 3.0, 3.0))
    wp3: Point = field(default_factory=lambda: Point(0.0, 3.0, 2.0))
    leg_T: Any = 3.0


@pytree
@dataclass(frozen=True)
class OuterGains:
    """Outer position loop (position references only; :mod:`jaxquad.references.outer_loop`).

    Attributes:
        kp_xy [1/s^2], kd_xy [1/s]: PD gains on horizontal position (``pd``, ``pid``);
        ki_xy [1/s^3]: the integral gain of ``pid`` (2: with kp = kd = 4 the ideal loop's
        poles are -2.84 and -0.58 +/- 0.61j, damping 0.69); lambda_xy [m^(1/2)/s^(3/2)],
        alpha_xy [m/s^3], c_xy [1/s]: the super-twisting position loop ``st`` (sliding
        variable de + c e); i_max [m/s^2]: the most acceleration the integral term of
        ``pid`` or ``st`` may command (5: about a tilt of 0.47 rad). kp_z, kd_z: on altitude
        (for the commanded vertical acceleration of the inversion). tilt_max [rad]: limit of
        the angle set-points. wn [rad/s], zeta: command filter of the set-points.
    """

    kp_xy: Any = 4.0
    kd_xy: Any = 4.0
    ki_xy: Any = 2.0
    lambda_xy: Any = 1.0
    alpha_xy: Any = 2.0
    c_xy: Any = 2.0
    i_max: Any = 5.0
    kp_z: Any = 4.0
    kd_z: Any = 4.0
    tilt_max: Any = 0.6
    wn: Any = 30.0
    zeta: Any = 1.0


@pytree
@dataclass(frozen=True)
class Params:
    """Everything a rollout needs that may vary between variants (see module docstring)."""

    plant: Plant = field(default_factory=Plant)
    model: Model = field(default_factory=Model)
    gains: Gains = field(default_factory=Gains)
    ref: RefParams = field(default_factory=RefParams)
    init: State = field(default_factory=State)
    disturbance: Disturbance = field(default_factory=Disturbance)
    noise: State = field(default_factory=State)
    outer: OuterGains = field(default_factory=OuterGains)
    wind: Wind = field(default_factory=Wind)
    sensor: Sensors = field(default_factory=Sensors)
    fault: RotorFault = field(default_factory=RotorFault)
    payload: Payload = field(default_factory=Payload)
    aero: Aero = field(default_factory=Aero)
    eps: Any = 0.05


#: The optional parts of the tree, in its order: each a plug-in's parameters, declared beside
#: the plug-in. A new plug-in's parameters: its field of :class:`Params` and one entry here.
PARTS: tuple[Part, ...] = (DISTURBANCE, NOISE, WIND, SENSOR, FAULT, PAYLOAD, AERO)
#: The same by field name.
PART_OF = {part.field: part for part in PARTS}


# ----------------------------------------------------------------------------- ranges
#: Allowed range of each leaf of the vehicle, gains, references and outer loop, by its last
#: name component (``m`` is the mass of the plant and of the model).
_RANGES: dict[str, Range] = {
    **{k: POSITIVE for k in ("m", "l", "Ixx", "Iyy", "Izz", "b", "d")},
    **{
        k: NON_NEGATIVE
        for k in ("Jr", "k1", "k2", "k3", "k4", "k5", "k6", "g", "tau_motor", "lam", "alpha")
    },
    "c": POSITIVE,
    **{
        k: NON_NEGATIVE
        for k in ("K", "kp", "ki", "kd", "tau_d", "omega", "gamma", "epsilon", "beta0")
    },
    **{k: POSITIVE for k in ("width", "mu", "lam_min")},
    "w_max": Range(positive, "> 0 (inf = no limit)", True),
    "u_max": Range(positive, "> 0 (inf = no saturation logic)", True),
    "eps": POSITIVE,
    **{k: NON_NEGATIVE for k in ("kp_xy", "kd_xy", "kp_z", "kd_z", "ki_xy")},
    **{k: NON_NEGATIVE for k in ("lambda_xy", "alpha_xy", "c_xy", "i_max")},
    "tilt_max": Range(lambda v: (v > 0) & (v < 1.5707963), "in (0, pi/2)"),
    "wn": POSITIVE,
    "zeta": POSITIVE,
    "leg_T": POSITIVE,
    "frame": Range(lambda v: (v == PLUS) | (v == X), FRAME_VALUES),
}
#: Ranges of the vehicle's leaves that only the plant has.
_PATH_RANGES: dict[str, Range] = {
    **{f"plant.eta{i}": Range(lambda v: (v > 0) & (v <= 1), "in (0, 1]") for i in range(1, 5)},
    "plant.tau_fall": Range(lambda v: (v >= 0) | (v == -1), ">= 0, or -1 (= tau_motor)"),
}


def _range_of(name: str) -> Range:
    """The :class:`~jaxquad.physics.param_base.Range` of the leaf at the canonical dotted key
    ``name``: its part's (finite if the part names none), else by its path or last name."""
    group, _, below = name.partition(".")
    if group in PART_OF:
        return PART_OF[group].ranges.get(below, FINITE)
    return _PATH_RANGES.get(name) or _RANGES.get(name.rsplit(".", 1)[-1], FINITE)


def allowed_range(name: str) -> str:
    """The allowed range of a leaf as text (``"> 0"``, ``">= 0"``, ``"finite"``)."""
    return _range_of(name).text


def _out_of_range(values: np.ndarray, pred, inf_ok: bool) -> np.ndarray:
    """True where a value is non-finite (inf allowed if ``inf_ok``) or fails ``pred``."""
    finite = np.isfinite(values) | (inf_ok & (values == np.inf))
    return ~finite | ~pred(np.where(np.isfinite(values), values, 1.0))


def validate(params: Params, dtype=np.float64) -> None:
    """Check every leaf against its allowed range, and the vehicle the leaves make together;
    raise :class:`ConfigError` on the first bad.

    Works on concrete values only (scalars or batched ``(N,)`` arrays): call it before
    ``jit``. Raises a message naming the dotted field, the value and the allowed range.
    The ranges hold for the values as the run will see them, cast to ``dtype`` (in float32
    ``plant.m = 1e-50`` is a zero mass and 1e39 is inf), and every finite non-zero value
    must be a normal number of ``dtype``: a denormal (``plant.m = 1e-45`` in float32) passes
    a range check but loses its precision, and every division by it overflows at t = 0.
    Then each part's check of several leaves together (the payload's changes must leave the
    true vehicle's mass and inertias positive:
    :func:`~jaxquad.physics.actuation_params.check_totals`).
    """
    info = np.finfo(dtype)
    for path, leaf in jax.tree_util.tree_flatten_with_path(params)[0]:
        name = dotted(path)
        given = np.asarray(leaf, dtype=float).ravel()
        with np.errstate(over="ignore", under="ignore"):
            values = given.astype(dtype).astype(float)
        pred, text, inf_ok = _range_of(name)
        bad = _out_of_range(values, pred, inf_ok)
        where = (lambda i: f" (variant {i})") if values.size > 1 else (lambda i: "")
        if bad.any():
            i = int(np.argmax(bad))
            # a value that is fine as given, and out of range only in the run's dtype
            cast = not _out_of_range(given[i : i + 1], pred, inf_ok)[0]
            seen = f" ({np.dtype(dtype).name}: {float(values[i])!r})" if cast else ""
            raise ConfigError(
                public_name(name),
                f"value {float(given[i])!r}{where(i)}{seen} is out of range; allowed: {text}"
                + ("" if np.isfinite(values[i]) or inf_ok or text == "finite" else ", finite"),
            )
        size = np.abs(given)
        odd = np.isfinite(given) & (given != 0) & ((size < info.tiny) | (size > info.max))
        if odd.any():
            i = int(np.argmax(odd))
            kind = "a denormal" if size[i] < info.tiny else "an overflow"
            raise ConfigError(
                public_name(name),
                f"value {float(given[i])!r}{where(i)} is not a normal {np.dtype(dtype).name} "
                f"number ({kind}); allowed: {text}, with |value| in [{float(info.tiny):.8g}, "
                f"{float(info.max):.8g}] or 0"
                + ("" if np.dtype(dtype) == np.float64 else " (wider with x64)"),
            )
    for part in PARTS:
        if part.check is not None:
            part.check(params, dtype)
