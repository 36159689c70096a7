"""Parameters as pytrees: every physical quantity and gain is a leaf.

Leaves can be swept by ``vmap`` (give a leaf shape ``(N,)``) and differentiated. The tree::

    Params
      plant  : Plant         the true vehicle (Table II) plus actuator knobs (w_max, tau_motor)
      model  : Model         the nominal vehicle the controller was designed with (Table II)
      gains  : Gains         per channel z, phi, theta, psi: ChannelGains(lam, alpha, c, u_max)
      ref    : RefParams     set-points of the ``hover`` and ``step`` references
      init   : State         initial state (zeros: level, at rest at z = 0)
      disturbance: Disturbance  external forces/torques, constant + sinusoid (zero)
      noise  : State         std of Gaussian noise on each measured state component (zero)
      wind   : Wind          mean wind, Dryden turbulence and 1-cosine gusts (still air)
      sensor : Sensors       per channel: latency, sample period, bias, quantisation (ideal)
      fault  : RotorFault    one rotor's thrust to a fraction from a time on (none)
      payload: Payload       a mass and inertia step at a time, unknown to the model (none)
      eps    : float         width of the smooth surrogate law (SPEC 6), used only when
                             ``Settings.smooth`` is on (tuning), never for reported results

Dotted keys address leaves the same way everywhere (CLI ``--set``, sweep specs):
``plant.m``, ``model.k1``, ``gains.z.lambda`` (alias of ``gains.z.lam``), ``gains.psi.c``,
``gains.z.u_max``, ``plant.w_max``, ``init.phi``, ``ref.z``, ``disturbance.fz.amp``,
``disturbance.tx.freq``, ``noise.phi``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import jax
import numpy as np

from jaxquad.errors import ConfigError
from jaxquad.physics.state import CHANNELS, State


def _pytree(cls):
    """Register a frozen dataclass as a pytree whose fields are all leaves (or subtrees)."""
    names = [f.name for f in dataclasses.fields(cls)]
    return jax.tree_util.register_dataclass(cls, data_fields=names, meta_fields=[])


@_pytree
@dataclass(frozen=True)
class Model:
    """Physical constants of a quadrotor (SPEC 4, Table II). SI units throughout.

    Attributes:
        m: mass [kg]. l: arm length [m]. Ixx, Iyy, Izz: principal inertias [kg m^2].
        Jr: rotor inertia [kg m^2]. b: lift coefficient [N s^2]. d: rotor drag coefficient
        [N m s^2]. k1, k2, k3: translational drag [N s/m] (eq 2.15). k4, k5, k6: rotational
        aerodynamic friction [N m s^2] (eq 2.10). g: gravity [m/s^2].
    """

    m: Any = 0.5
    l: Any = 0.5
    Ixx: Any = 0.005
    Iyy: Any = 0.005
    Izz: Any = 0.01
    Jr: Any = 2.8385e-5
    b: Any = 2.9e-5
    d: Any = 3e-7
    k1: Any = 0.3729
    k2: Any = 0.3729
    k3: Any = 0.3729
    k4: Any = 5.56e-4
    k5: Any = 5.56e-4
    k6: Any = 5.56e-4
    g: Any = 9.81


@_pytree
@dataclass(frozen=True)
class Plant(Model):
    """The true vehicle: Table II plus actuator knobs (SPEC 3).

    Attributes:
        w_max: rotor speed limit [rad/s]; ``inf`` (default, the paper) means no limit.
        tau_motor: first-order motor time constant [s] (of a rising speed, and of a falling
            one unless ``tau_fall`` says otherwise); 0 (default) means no lag.
        tau_fall: time constant of a falling rotor speed [s] (a motor brakes slower or
            faster than it spins up); -1 (default): the same as ``tau_motor``.
        eta1..eta4: thrust efficiency of each rotor, in (0, 1] (manufacturing spread, a worn
            propeller): rotor i makes eta_i b w_i^2 of thrust and eta_i d w_i^2 of drag
            torque. 1 (default) is the nominal rotor. The mixer does not know them.
    """

    w_max: Any = math.inf
    tau_motor: Any = 0.0
    tau_fall: Any = -1.0
    eta1: Any = 1.0
    eta2: Any = 1.0
    eta3: Any = 1.0
    eta4: Any = 1.0


@_pytree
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


@_pytree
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


@_pytree
@dataclass(frozen=True)
class RefParams:
    """Reference leaves. ``step``: constant set-points z [m], phi, theta, psi [rad] (``hover``
    uses z only). ``oblique-helix-v``: drift speed v [m/s]. ``waypoints``: wp0..wp3 [m] and
    the duration of each leg leg_T [s]."""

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


@_pytree
@dataclass(frozen=True)
class OuterGains:
    """Outer position loop (position references only; :mod:`jaxquad.references.outer_loop`).

    Attributes:
        kp_xy [1/s^2], kd_xy [1/s]: PD gains on horizontal position; kp_z, kd_z: on altitude
        (for the commanded vertical acceleration of the inversion). tilt_max [rad]: limit of
        the angle set-points. wn [rad/s], zeta: command filter of the set-points.
    """

    kp_xy: Any = 4.0
    kd_xy: Any = 4.0
    kp_z: Any = 4.0
    kd_z: Any = 4.0
    tilt_max: Any = 0.6
    wn: Any = 30.0
    zeta: Any = 1.0


@_pytree
@dataclass(frozen=True)
class Wave:
    """A constant plus a sinusoid: const + amp * sin(2 pi freq t + phase).

    Units of const and amp are those of the quantity (N or N m); freq in Hz, phase in rad.
    """

    const: Any = 0.0
    amp: Any = 0.0
    freq: Any = 0.0
    phase: Any = 0.0


@_pytree
@dataclass(frozen=True)
class Disturbance:
    """External disturbance on the plant: forces fx, fy, fz [N] in the world frame, torques
    tx, ty, tz [N m] about the body axes, each a :class:`Wave`. Zero by default."""

    fx: Wave = field(default_factory=Wave)
    fy: Wave = field(default_factory=Wave)
    fz: Wave = field(default_factory=Wave)
    tx: Wave = field(default_factory=Wave)
    ty: Wave = field(default_factory=Wave)
    tz: Wave = field(default_factory=Wave)


@_pytree
@dataclass(frozen=True)
class Vec3:
    """A world-frame vector: x, y, z components (z up)."""

    x: Any = 0.0
    y: Any = 0.0
    z: Any = 0.0


@_pytree
@dataclass(frozen=True)
class Turbulence:
    """Dryden turbulence, MIL-F-8785C low-altitude form (:mod:`jaxquad.environment.dryden`).

    Attributes:
        w20: wind speed at 20 ft (6.1 m) [m/s], which sets the intensities (sigma_w = 0.1 w20,
            sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4, h in ft); 0 (default) is
            no turbulence.
        altitude: the altitude the length scales and intensities are taken at [m], in
            [3.048, 304.8] (10 to 1000 ft, where the low-altitude form holds).
        v_min: the least speed [m/s] at which the frozen field is carried past the vehicle
            (Taylor's hypothesis with V = max(|wind.mean|, v_min): a hovering vehicle sees the
            field blown past it by the mean wind).
    """

    w20: Any = 0.0
    altitude: Any = 10.0
    v_min: Any = 1.0


@_pytree
@dataclass(frozen=True)
class Gust:
    """A discrete 1-cosine gust on one world axis: amp/2 (1 - cos(2 pi (t - start) /
    duration)) for start <= t <= start + duration, zero otherwise (peak ``amp`` [m/s] at
    mid-duration). ``start`` [s], ``duration`` [s] > 0."""

    start: Any = 0.0
    duration: Any = 1.0
    amp: Any = 0.0


@_pytree
@dataclass(frozen=True)
class Gusts:
    """One :class:`Gust` per world axis."""

    x: Gust = field(default_factory=Gust)
    y: Gust = field(default_factory=Gust)
    z: Gust = field(default_factory=Gust)


@_pytree
@dataclass(frozen=True)
class Wind:
    """The air's velocity [m/s] in the world frame: mean + Dryden turbulence + gusts
    (:mod:`jaxquad.environment.wind`). Translational drag acts on the airspeed (v - v_wind).
    Still air by default."""

    mean: Vec3 = field(default_factory=Vec3)
    turbulence: Turbulence = field(default_factory=Turbulence)
    gust: Gusts = field(default_factory=Gusts)


@_pytree
@dataclass(frozen=True)
class SensorChannel:
    """How one channel's output y and its rate dy are measured (:mod:`jaxquad.sensing.realistic`).

    Units: those of the channel (z: m and m/s; angles: rad and rad/s).

    Attributes:
        latency: transport delay in whole control samples, in [0, Settings.latency_buffer].
        period: the sensor's sample period in whole control samples (>= 1): a new reading
            every ``period`` samples, held in between.
        bias, rate_bias: constant offsets of y and dy.
        quant, rate_quant: quantisation steps of y and dy (0: none).
        tau_diff: time constant [s] of the filtered-difference differentiator that estimates
            dy from the measured y when ``Settings.rates = "differentiator"``.
    Gaussian noise is ``noise.<state>`` (added before quantisation).
    """

    latency: Any = 0.0
    period: Any = 1.0
    bias: Any = 0.0
    rate_bias: Any = 0.0
    quant: Any = 0.0
    rate_quant: Any = 0.0
    tau_diff: Any = 0.01


@_pytree
@dataclass(frozen=True)
class Sensors:
    """One :class:`SensorChannel` per controlled channel z, phi, theta, psi, and ``latency``
    [whole control samples]: a transport delay common to every channel, added to each
    channel's own (one leaf to sweep "the sensor delay")."""

    latency: Any = 0.0
    z: SensorChannel = field(default_factory=SensorChannel)
    phi: SensorChannel = field(default_factory=SensorChannel)
    theta: SensorChannel = field(default_factory=SensorChannel)
    psi: SensorChannel = field(default_factory=SensorChannel)


@_pytree
@dataclass(frozen=True)
class RotorFault:
    """A rotor fault: from time ``t`` [s] on, rotor ``rotor`` (1..4) makes ``fraction`` (in
    [0, 1]; 0: no thrust at all) of its thrust and drag torque. ``fraction = 1`` (default):
    no fault."""

    rotor: Any = 1.0
    t: Any = 0.0
    fraction: Any = 1.0


@_pytree
@dataclass(frozen=True)
class Payload:
    """A payload picked up (positive) or dropped (negative) at time ``t`` [s]: the true mass
    changes by ``m`` [kg] and the inertias by ``Ixx``, ``Iyy``, ``Izz`` [kg m^2]. The model
    (the controller) does not know. Zero (default): no change."""

    t: Any = 0.0
    m: Any = 0.0
    Ixx: Any = 0.0
    Iyy: Any = 0.0
    Izz: Any = 0.0


@_pytree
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
    eps: Any = 0.05


def uses_disturbance(params: Params) -> bool:
    """True when any disturbance amplitude or constant is non-zero (concrete values)."""
    d = params.disturbance
    return any(
        np.any(np.asarray(getattr(w, k)) != 0)
        for w in (d.fx, d.fy, d.fz, d.tx, d.ty, d.tz)
        for k in ("const", "amp")
    )


def uses_noise(params: Params) -> bool:
    """True when any measurement-noise standard deviation is non-zero (concrete values)."""
    return any(np.any(np.asarray(v) != 0) for v in params.noise)


def _differs(tree, default) -> bool:
    """True when any leaf of ``tree`` differs from the same leaf of ``default`` (concrete)."""
    return any(
        np.any(np.asarray(a) != np.asarray(b))
        for a, b in zip(jax.tree.leaves(tree), jax.tree.leaves(default))
    )


def uses_wind(params: Params) -> bool:
    """True when the air moves: a mean wind, turbulence or a gust amplitude (concrete)."""
    w = params.wind
    moving = (w.mean, w.turbulence.w20, w.gust.x.amp, w.gust.y.amp, w.gust.z.amp)
    return any(np.any(np.asarray(v) != 0) for v in jax.tree.leaves(moving))


def uses_turbulence(params: Params) -> bool:
    """True when the Dryden turbulence is not zero (concrete ``wind.turbulence.w20``)."""
    return bool(np.any(np.asarray(params.wind.turbulence.w20) != 0))


def uses_sensing(params: Params) -> bool:
    """True when any ``sensor.*`` leaf differs from the ideal sensor (concrete values)."""
    return _differs(params.sensor, Sensors())


def channel_latencies(sensor: Sensors) -> list:
    """Each channel's total latency [control samples]: the common plus its own."""
    return [sensor.latency + getattr(sensor, ch).latency for ch in CHANNELS]


def max_latency(params: Params) -> int:
    """The largest total latency of any channel and variant [control samples] (concrete)."""
    lat = [np.asarray(v, float) for v in channel_latencies(params.sensor)]
    return int(max(np.max(v) for v in lat))


def uses_actuation(params: Params) -> bool:
    """True when a rotor is not nominal: an efficiency below 1, a fault, or a fall time
    constant of its own (concrete values)."""
    p = params.plant
    effs = (p.eta1, p.eta2, p.eta3, p.eta4, params.fault.fraction)
    return any(np.any(np.asarray(v) != 1) for v in effs) or np.any(np.asarray(p.tau_fall) != -1)


def uses_payload(params: Params) -> bool:
    """True when the payload changes the mass or an inertia (concrete values)."""
    q = params.payload
    return any(np.any(np.asarray(v) != 0) for v in (q.m, q.Ixx, q.Iyy, q.Izz))


# ----------------------------------------------------------------------------- ranges
def _positive(v):
    return v > 0


def _non_negative(v):
    return v >= 0


#: Allowed range of each leaf, by its last name component: (predicate, text, inf allowed).
_RANGES: dict[str, tuple[Callable, str, bool]] = {
    **{k: (_positive, "> 0", False) for k in ("m", "l", "Ixx", "Iyy", "Izz", "b", "d")},
    **{
        k: (_non_negative, ">= 0", False)
        for k in ("Jr", "k1", "k2", "k3", "k4", "k5", "k6", "g", "tau_motor", "lam", "alpha")
    },
    "c": (_positive, "> 0", False),
    **{
        k: (_non_negative, ">= 0", False)
        for k in ("K", "kp", "ki", "kd", "tau_d", "omega", "gamma", "epsilon", "beta0")
    },
    **{k: (_positive, "> 0", False) for k in ("width", "mu", "lam_min")},
    "w_max": (_positive, "> 0 (inf = no limit)", True),
    "u_max": (_positive, "> 0 (inf = no saturation logic)", True),
    "eps": (_positive, "> 0", False),
    "freq": (_non_negative, ">= 0", False),
    **{k: (_non_negative, ">= 0", False) for k in ("kp_xy", "kd_xy", "kp_z", "kd_z")},
    "tilt_max": (lambda v: (v > 0) & (v < 1.5707963), "in (0, pi/2)", False),
    "wn": (_positive, "> 0", False),
    "zeta": (_positive, "> 0", False),
    "leg_T": (_positive, "> 0", False),
}
#: Ranges that depend on the group, not only on the last name (noise std is not a state).
_GROUP_RANGES = {"noise": (_non_negative, ">= 0", False)}


def _whole(v):
    return v == np.round(v)


def _finite(v):
    return np.ones_like(v, bool)


#: Ranges of leaves whose last name means something else elsewhere (``payload.m`` is a
#: change of mass, ``wind.mean.z`` a speed). Checks against the horizon (a fault time in
#: [0, T], a latency shorter than the run) are in :func:`jaxquad.sim.features.check_horizon`.
_PATH_RANGES: dict[str, tuple[Callable, str, bool]] = {
    **{f"plant.eta{i}": (lambda v: (v > 0) & (v <= 1), "in (0, 1]", False) for i in range(1, 5)},
    "plant.tau_fall": (lambda v: (v >= 0) | (v == -1), ">= 0, or -1 (= tau_motor)", False),
    **{f"wind.mean.{a}": (_finite, "finite", False) for a in "xyz"},
    "wind.turbulence.w20": (_non_negative, ">= 0", False),
    "wind.turbulence.altitude": (
        lambda v: (v >= 3.048) & (v <= 304.8),
        "in [3.048, 304.8] (10 to 1000 ft, the low-altitude form)",
        False,
    ),
    "wind.turbulence.v_min": (_positive, "> 0", False),
    **{f"wind.gust.{a}.start": (_non_negative, ">= 0", False) for a in "xyz"},
    **{f"wind.gust.{a}.duration": (_positive, "> 0", False) for a in "xyz"},
    **{f"wind.gust.{a}.amp": (_finite, "finite", False) for a in "xyz"},
    "sensor.latency": (
        lambda v: (v >= 0) & _whole(v),
        "a whole number of samples >= 0",
        False,
    ),
    **{
        f"sensor.{ch}.{name}": rng
        for ch in CHANNELS
        for name, rng in {
            "latency": (lambda v: (v >= 0) & _whole(v), "a whole number of samples >= 0", False),
            "period": (lambda v: (v >= 1) & _whole(v), "a whole number of samples >= 1", False),
            "bias": (_finite, "finite", False),
            "rate_bias": (_finite, "finite", False),
            "quant": (_non_negative, ">= 0 (0: none)", False),
            "rate_quant": (_non_negative, ">= 0 (0: none)", False),
            "tau_diff": (_positive, "> 0", False),
        }.items()
    },
    "fault.rotor": (
        lambda v: (v >= 1) & (v <= 4) & _whole(v),
        "one of 1, 2, 3, 4",
        False,
    ),
    "fault.t": (_non_negative, ">= 0", False),
    "fault.fraction": (lambda v: (v >= 0) & (v <= 1), "in [0, 1]", False),
    "payload.t": (_non_negative, ">= 0", False),
    **{f"payload.{k}": (_finite, "finite", False) for k in ("m", "Ixx", "Iyy", "Izz")},
}

_ALIASES = {"lambda": "lam"}
#: The names users write for fields whose Python name differs (``lambda`` is a keyword).
_PUBLIC = {v: k for k, v in _ALIASES.items()}


def public_name(key: str) -> str:
    """The dotted key as users write it (``gains.z.lam`` -> ``gains.z.lambda``)."""
    return ".".join(_PUBLIC.get(p, p) for p in key.split("."))


def leaf_paths(params: Params) -> list[str]:
    """All dotted leaf names of a parameter tree, e.g. ``['plant.m', ..., 'eps']``."""
    out = []
    for path, _ in jax.tree_util.tree_flatten_with_path(params)[0]:
        out.append(".".join(_key_name(k) for k in path))
    return out


def _key_name(k) -> str:
    return str(getattr(k, "name", getattr(k, "key", getattr(k, "idx", k))))


def _range_of(name: str):
    """(predicate, text, inf allowed) of the leaf at the canonical dotted key ``name``."""
    return (
        _PATH_RANGES.get(name)
        or _GROUP_RANGES.get(name.split(".", 1)[0])
        or _RANGES.get(name.rsplit(".", 1)[-1], (_finite, "finite", False))
    )


def allowed_range(name: str) -> str:
    """The allowed range of a leaf as text (``"> 0"``, ``">= 0"``, ``"finite"``)."""
    return _range_of(name)[1]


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
    The payload's changes must leave the true vehicle's mass and inertias positive
    (:func:`check_totals`).
    """
    info = np.finfo(dtype)
    for path, leaf in jax.tree_util.tree_flatten_with_path(params)[0]:
        name = ".".join(_key_name(k) for k in path)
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
    check_totals(params, dtype)


#: The plant's quantities a payload changes, and their units.
_TOTALS = {"m": ("mass", "kg"), "Ixx": ("inertia Ixx", "kg m^2"),
           "Iyy": ("inertia Iyy", "kg m^2"), "Izz": ("inertia Izz", "kg m^2")}  # fmt: skip


def check_totals(params: Params, dtype=np.float64) -> None:
    """Refuse a payload step that leaves the true vehicle with a mass or an inertia <= 0
    from ``payload.t`` on (``plant.m + payload.m`` and the same for each inertia, in
    ``dtype``, for every variant): the vehicle flown must exist at every time."""
    for k, (what, unit) in _TOTALS.items():
        base, step = np.broadcast_arrays(
            np.asarray(getattr(params.plant, k), float),
            np.asarray(getattr(params.payload, k), float),
        )
        base, step = base.ravel(), step.ravel()
        with np.errstate(over="ignore", under="ignore", invalid="ignore"):
            total = (base.astype(dtype) + step.astype(dtype)).astype(float)
        bad = ~(total > 0)
        if bad.any():
            i = int(np.argmax(bad))
            where = f" (variant {i})" if total.size > 1 else ""
            raise ConfigError(
                f"payload.{k}",
                f"value {float(step[i])!r}{where} leaves a true {what} plant.{k} + payload.{k} "
                f"= {float(total[i]):g} {unit} from payload.t on; allowed: payload.{k} > "
                f"-plant.{k} = {-float(base[i]):g} (positive at every time)",
            )


# ----------------------------------------------------------------------------- dotted keys
def _resolve(obj, parts: list[str], full: str):
    """Walk ``parts`` into ``obj``; return the list of (container, field name) visited."""
    chain = []
    for part in parts:
        name = _ALIASES.get(part, part)
        fields = _fields_of(obj)
        if fields is None or name not in fields:
            allowed = (
                ", ".join(_PUBLIC.get(f, f) for f in fields)
                if fields
                else "(a leaf has no sub-fields)"
            )
            raise ConfigError(full, f"unknown key {part!r}; allowed here: {allowed}")
        chain.append((obj, name))
        obj = getattr(obj, name)
    return chain, obj


def _fields_of(obj):
    if dataclasses.is_dataclass(obj):
        return [f.name for f in dataclasses.fields(obj)]
    if hasattr(obj, "_fields"):
        return list(obj._fields)
    return None


def _replace(obj, name, value):
    if dataclasses.is_dataclass(obj):
        return dataclasses.replace(obj, **{name: value})
    return obj._replace(**{name: value})


def canonical_key(key: str, params: Params | None = None) -> str:
    """Validate a dotted key against the tree and return it with aliases resolved.

    ``gains.z.lambda`` -> ``gains.z.lam``. Raises :class:`ConfigError` for unknown keys and
    for keys that name a subtree rather than a leaf.
    """
    params = Params() if params is None else params
    chain, leaf = _resolve(params, key.split("."), key)
    if _fields_of(leaf) is not None:
        raise ConfigError(
            key, f"names a group, not a value; add one of: {', '.join(_fields_of(leaf))}"
        )
    return ".".join(name for _, name in chain)


def get(params: Params, key: str):
    """The leaf at a dotted key."""
    return _resolve(params, key.split("."), key)[1]


def with_values(params: Params, values: dict[str, Any]) -> Params:
    """Return ``params`` with the leaves at the given dotted keys replaced.

    Works with traced values too, so ``jax.vmap(lambda v: run(with_values(base, v)))`` sweeps
    any leaf. Keys are checked (``ConfigError`` on an unknown one); ranges are not; call
    :func:`validate` on the result for that.
    """
    for key, value in values.items():
        chain, leaf = _resolve(params, key.split("."), key)
        if _fields_of(leaf) is not None:
            raise ConfigError(
                key, f"names a group, not a value; add one of: {', '.join(_fields_of(leaf))}"
            )
        new = value
        for obj, name in reversed(chain):
            new = _replace(obj, name, new)
        params = new
    return params


def parse_value(key: str, text: str) -> float:
    """Parse the VALUE of a ``KEY=VALUE`` override: a float, or ``inf``."""
    try:
        return float(text)
    except ValueError:
        raise ConfigError(key, f"value {text!r} is not a number") from None


def parse_assignments(items: list[str], params: Params | None = None) -> dict[str, float]:
    """Parse ``["plant.m=0.6", "gains.z.lambda=40"]`` into ``{"plant.m": 0.6, ...}``."""
    out = {}
    for item in items:
        if "=" not in item:
            raise ConfigError(item, "expected KEY=VALUE, e.g. plant.m=0.6")
        key, text = item.split("=", 1)
        key = canonical_key(key.strip(), params)
        out[key] = parse_value(key, text.strip())
    return out


def gains_from_mapping(table: dict, base: Gains | None = None) -> Gains:
    """Build :class:`Gains` from a nested mapping ``{"z": {"lambda": 40, ...}, ...}``.

    This is the layout of a ``gains.toml`` file (written by the tuner, read by
    ``jaxquad simulate --gains FILE``). Unknown channels or gain names raise ConfigError.
    """
    params = Params(gains=base or Gains())
    table = table.get("gains", table)
    flat = {}
    for channel, entries in table.items():
        if channel == "tuned_for":  # provenance written by the tuner, not a gain
            continue
        if channel not in CHANNELS or not isinstance(entries, dict):
            raise ConfigError(
                f"gains.{channel}", f"unknown channel; allowed: {', '.join(CHANNELS)}"
            )
        for name, value in entries.items():
            key = canonical_key(f"gains.{channel}.{name}", params)
            if not isinstance(value, (int, float)) or isinstance(value, bool):
                raise ConfigError(public_name(key), f"value {value!r} is not a number")
            flat[key] = float(value)
    return with_values(params, flat).gains
