"""Static simulation settings: everything that changes shapes or code paths.

A :class:`Settings` is hashable and is passed to ``jit`` as a static argument; changing
any field recompiles, changing a :class:`~jaxquad.physics.params.Params` leaf does not.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from jaxquad.control.registry import CONTROLLERS, LAW_ALIASES
from jaxquad.errors import ConfigError
from jaxquad.references.gust_rejection import RECOVERY_BAND
from jaxquad.references.outer_loop import OUTER_LOOPS
from jaxquad.references.paths import HEADINGS
from jaxquad.references.registry import POSITION_REFERENCES, REFERENCES

LAWS = tuple(LAW_ALIASES)
RATES = ("measured", "differentiator")
AERO_MOMENTS = ("signed", "paper")


@dataclass(frozen=True)
class Settings:
    """How to simulate (SPEC 7).

    Attributes:
        T: horizon [s]. dt: plant (RK4) step [s]; must divide T.
        dt_ctrl: controller sample time [s]; a whole multiple of dt (None: equal to dt).
        controller: the control law, a name of :data:`jaxquad.control.registry.CONTROLLERS`:
            ``"st-equivalent"`` (model-based equivalent control + super-twisting, default),
            ``"st-paper"`` (super-twisting drives the input directly, eq 3.3), ``"smc"``,
            ``"smc-sat"``, ``"pid"``, ... (docs/controllers.md).
        law: the older name of the two super-twisting laws: ``"equivalent"`` or ``"paper"``
            set ``controller`` to ``"st-equivalent"`` or ``"st-paper"`` (a registered
            controller's name sets it as given). When given, it wins over ``controller``,
            and is stored as None (so equal settings compare equal).
        reference: angle references ``"attitude"`` (eq 3.17), ``"hover"``, ``"step"``, and the
            paper's literal helix runs ``"helix-literal"``, ``"oblique-helix-literal"`` (metres
            fed to angle references: they leave (2.1), a labelled reproduction); position
            references ``"helix"``, ``"oblique-helix"``, ``"oblique-helix-v"``, ``"waypoints"``
            and ``"hold"`` (hold the point ``ref.x, ref.y, ref.z`` at heading ``ref.psi``)
            flown with the outer loop of :mod:`jaxquad.references.outer_loop`.
        outer: position references: the outer loop (:mod:`jaxquad.references.outer_loop`):
            ``"pid"`` (default: PD plus an integral of the position error with anti-windup,
            so a steady wind leaves no offset), ``"pd"`` (no integral: a steady horizontal
            force per mass delta leaves an offset delta/kp_xy) or ``"st"`` (a super-twisting
            position loop, gains ``outer.lambda_xy``, ``outer.alpha_xy``, ``outer.c_xy``).
        yaw: position references: ``"constant"`` (psi_d = 0; ``hold``: ``ref.psi``) or
            ``"path"`` (heading; not for ``hold``, a point has none).
        start: position references: ``"trajectory"`` (on the path at t = 0, with its
            velocity; ``hold``: on its point, at rest, heading ``ref.psi``) or ``"rest"``
            (``Params.init``, at rest). ``Params.init`` offsets add to the trajectory start.
        max_position_error: failure when |p - p_ref| exceeds this [m] (SPEC 8).
        failure_checks: the failure checks of SPEC 8 (non-finite state, angle and distance
            bounds); off only for the inertness analysis (:mod:`jaxquad.sim.inert`), which
            asks what reaches the recorded outputs through the dynamics, not through a
            safety bound that reads the whole state.
        position_tolerance: position references: a flight converged only if its final x, y
            and z errors are below this [m]; the loop records, per axis, the last time the
            error was within it (when a lost flight left its path for good).
        recovery_band: ``hold``: the band [m] of |p_ref - p| that the recovery time after a
            gust is measured to (:mod:`jaxquad.references.gust_rejection`).
        aero_moment: ``"signed"`` (k w|w|, default) or ``"paper"`` (k w^2, eq 2.10 literally).
        x64: float64 instead of float32 (enabled for the duration of each call,
            :func:`jaxquad._xla.precision.float64`, never process-wide).
        record_every: keep the trajectory every this many control samples (0: keep none,
            only the indices in the scan carry); must divide the number of control samples.
        smooth: use the smooth surrogate law of SPEC 6 (tanh of width ``Params.eps``); for
            gradient-based tuning only, never for reported results. ``"straight-through"``:
            the true law forward with the surrogate's derivatives backward (tuning).
        unroll: ``lax.scan`` unroll factor of the control-sample loop (speed only).
        checkpoint_every: for gradients: checkpoint the scan in blocks of this many control
            samples (0: none), so reverse mode stores n/b + b carries instead of n.
        truncate_gradient: with ``checkpoint_every``: stop gradients of the dynamic state at
            each block boundary (truncated backpropagation, for chattering loops whose
            sensitivities explode); the indices still accumulate over the whole run.
        max_distance: failure when |position| exceeds this [m] (SPEC 8).
        disturbance: evaluate the external disturbance (``Params.disturbance``) in the plant.
        noise: add Gaussian measurement noise (``Params.noise``) to the state the controller
            sees. Both are static so that the default loop pays nothing for them;
            :func:`~jaxquad.sim.batch.simulate` turns them on when the parameters need them.
        wind: the wind environment (``Params.wind``: mean, Dryden turbulence, gusts; drag
            on the airspeed). turbulence: with ``wind``, the Dryden filters run (on when
            ``wind.turbulence.w20`` is non-zero or varied; off, a mean wind and gusts act
            alone). sensing: the realistic sensor (``Params.sensor``: latency,
            sample period, bias, quantisation; with ``noise`` its Gaussian noise).
        latency_buffer: measurements the sensor's delay line holds [control samples]: the
            largest ``sensor.<ch>.latency`` a run may use (static: it sets the carry's size).
        rates: ``"measured"`` (default) or ``"differentiator"``: the channel rates the
            controller sees are estimated from the measured outputs by a filtered difference
            (``sensor.<ch>.tau_diff``) instead of measured (needs ``sensing``).
        actuation: per-rotor efficiency (``plant.eta1..4``), the rotor fault (``Params.fault``)
            and a separate fall time constant (``plant.tau_fall``). payload: the mass and
            inertia step (``Params.payload``). Like ``disturbance`` and ``noise`` these four
            are static, off by default, and turned on by :func:`~jaxquad.sim.batch.simulate`
            when the parameters use them (:func:`jaxquad.sim.features.with_features`).
        aero: the aerodynamic wrench of the airspeed (``Params.aero``: parasitic drag, rotor
            and induced drag, blade flapping; :mod:`jaxquad.physics.aerodynamics`), on when
            a coefficient is non-zero or an ``aero.*`` key is varied; off, the plant is the
            plain model's (not to be confused with ``aero_moment``, the shape of its
            rotational friction).
        rotor_limit: a finite rotor speed limit may bind (``plant.w_max`` finite in some
            variant, or varied): the integral outer loops then hold their integral while
            the thrust a command needs exceeds 4 b w_max^2 (off: that check is not compiled,
            every w_max being inf); :func:`~jaxquad.sim.features.with_features` turns it on.
        stability: accumulate the a-posteriori bounds of condition (3.4) in the carry
            (:mod:`jaxquad.stability.a_posteriori`); ``stability_q`` is the q used when U_M is infinite.
        guard_nonfinite: a plant step that would make the state or an index sum non-finite
            is not taken (the variant fails, keeping its last finite state and sums). It
            slows every step (benchmarks/README.md, item 17), so
            :func:`~jaxquad.sim.batch.simulate` and
            ``simulate_batch`` run without it and re-run only the variants that went
            non-finite with it; a bare :func:`~jaxquad.sim.closed_loop.rollout` without it may
            return NaN or inf for such a variant.
    """

    T: float = 10.0
    dt: float = 1e-3
    dt_ctrl: float | None = None
    controller: str = "st-equivalent"
    law: str | None = None
    reference: str = "attitude"
    aero_moment: str = "signed"
    x64: bool = False
    record_every: int = 0
    smooth: bool | str = False
    unroll: int = 1
    checkpoint_every: int = 0
    truncate_gradient: bool = False
    max_distance: float = 1000.0
    disturbance: bool = False
    noise: bool = False
    stability: bool = False
    stability_q: float = 0.5
    outer: str = "pid"
    yaw: str = "constant"
    start: str = "trajectory"
    max_position_error: float = 100.0
    position_tolerance: float = 0.5
    recovery_band: float = RECOVERY_BAND
    guard_nonfinite: bool = False
    failure_checks: bool = True
    wind: bool = False
    turbulence: bool = False
    sensing: bool = False
    latency_buffer: int = 0
    rates: str = "measured"
    actuation: bool = False
    payload: bool = False
    aero: bool = False
    rotor_limit: bool = False

    def __post_init__(self):
        if self.dt_ctrl is None:
            object.__setattr__(self, "dt_ctrl", self.dt)
        if self.law is not None:
            self._fold_law()
        self.validate()

    def _fold_law(self) -> None:
        """``law = "paper"`` is ``controller = "st-paper"`` (see the class docstring)."""
        known = {**{n: n for n in CONTROLLERS}, **LAW_ALIASES}
        if not isinstance(self.law, str) or self.law not in known:
            raise ConfigError(
                "settings.law", f"unknown value {self.law!r}; allowed: {', '.join(known)}"
            )
        object.__setattr__(self, "controller", known[self.law])
        object.__setattr__(self, "law", None)

    # ------------------------------------------------------------------ derived sizes
    @property
    def position(self) -> bool:
        """True for position references (outer loop on)."""
        return self.reference in POSITION_REFERENCES

    @property
    def substeps(self) -> int:
        """Plant RK4 steps per control sample."""
        return int(round(self.dt_ctrl / self.dt))

    @property
    def n_ctrl(self) -> int:
        """Number of control samples over [0, T)."""
        return int(round(self.T / self.dt_ctrl))

    @property
    def n_steps(self) -> int:
        """Number of plant steps over [0, T)."""
        return self.n_ctrl * self.substeps

    # ------------------------------------------------------------------ checks
    def validate(self) -> None:
        """Raise :class:`ConfigError` naming the field, value and allowed range."""
        self._check_types()
        self._check_times()
        self._check_choices()
        self._check_counts()
        self._check_gradient_options()

    def _check_types(self) -> None:
        """Strict types: a bool is not a number and a string is not a bool (``x64 = "no"``
        must not run float64)."""
        for name in _NUMBERS:
            v = getattr(self, name)
            if not _is_number(v):
                raise ConfigError(f"settings.{name}", f"value {v!r} is not a number")
        for name in _FLAGS:
            v = getattr(self, name)
            if not isinstance(v, (bool, np.bool_)):
                raise ConfigError(f"settings.{name}", f"value {v!r} is not a boolean (true/false)")
        for name in _CHOICES:
            v = getattr(self, name)
            if not isinstance(v, str):
                raise ConfigError(f"settings.{name}", f"value {v!r} is not a string")
        for name in ("record_every", "unroll", "checkpoint_every", "latency_buffer"):
            v = getattr(self, name)
            if not isinstance(v, numbers.Integral) or isinstance(v, (bool, np.bool_)):
                raise ConfigError(f"settings.{name}", f"value {v!r} is not an integer")

    def _check_times(self) -> None:
        # in float32 (the default dtype) anything above ~3.4e38 is inf; a bound far below
        # that keeps T/dt and every time a finite, exact-enough float32 number
        for name in (
            "T",
            "dt",
            "dt_ctrl",
            "max_distance",
            "max_position_error",
            "position_tolerance",
            "recovery_band",
        ):
            v = getattr(self, name)
            if not math.isfinite(v) or not 0 < v <= MAX_TIME:
                raise ConfigError(
                    f"settings.{name}",
                    f"value {v!r} is out of range; allowed: finite, > 0 and <= {MAX_TIME:g}",
                )
        if not _is_multiple(self.T, self.dt):
            raise ConfigError(
                "settings.dt",
                f"value {self.dt!r} does not divide T = {self.T!r}; allowed: T/dt a whole number",
            )
        if not _is_multiple(self.dt_ctrl, self.dt):
            raise ConfigError(
                "settings.dt_ctrl",
                f"value {self.dt_ctrl!r} is not a whole multiple "
                f"of dt = {self.dt!r}; allowed: dt_ctrl = k*dt, k = 1, 2, ...",
            )
        if not _is_multiple(self.T, self.dt_ctrl):
            raise ConfigError(
                "settings.dt_ctrl",
                f"value {self.dt_ctrl!r} does not divide "
                f"T = {self.T!r}; allowed: T/dt_ctrl a whole number",
            )
        if self.T / self.dt > MAX_STEPS:
            raise ConfigError(
                "settings.T",
                f"T/dt = {self.T / self.dt:.3g} plant steps is out of range; allowed: at most "
                f"{MAX_STEPS:.0e} per run (each takes time; split the horizon or raise dt)",
            )

    def _check_choices(self) -> None:
        for name, allowed in (
            ("controller", tuple(CONTROLLERS)),  # read now: one may be registered later
            ("reference", REFERENCES),
            ("aero_moment", AERO_MOMENTS),
            ("yaw", ("constant", "path")),
            ("start", ("trajectory", "rest")),
            ("rates", RATES),
            ("outer", tuple(OUTER_LOOPS)),
        ):
            if getattr(self, name) not in allowed:
                raise ConfigError(
                    f"settings.{name}",
                    f"unknown value {getattr(self, name)!r}; allowed: {', '.join(allowed)}",
                )
        if self.yaw == "path" and self.reference in HEADINGS:
            raise ConfigError(
                "settings.yaw",
                f'value "path" does not apply to reference {self.reference!r} (a still point '
                'has no path heading; it holds ref.psi); allowed: "constant"',
            )
        if self.stability and not CONTROLLERS[self.controller].STABILITY:
            with_theory = [n for n, c in CONTROLLERS.items() if c.STABILITY]
            raise ConfigError(
                "settings.stability",
                f"condition (3.4) does not apply to the controller {self.controller!r}; "
                f"allowed with: {', '.join(with_theory)}",
            )
        if not 0 < self.stability_q < 1:
            raise ConfigError(
                "settings.stability_q",
                f"value {self.stability_q!r} is out of range; allowed: 0 < q < 1",
            )

    def _check_counts(self) -> None:
        if not 0 <= self.latency_buffer < self.n_ctrl:
            raise ConfigError(
                "settings.latency_buffer",
                f"value {self.latency_buffer!r} is out of range; allowed: 0 <= latency_buffer "
                f"< the {self.n_ctrl} control samples of the run",
            )
        if self.rates == "differentiator" and not self.sensing:
            raise ConfigError(
                "settings.rates", 'value "differentiator" needs settings.sensing = true'
            )
        for name in ("record_every", "unroll"):
            v = getattr(self, name)
            if v < (0 if name == "record_every" else 1):
                raise ConfigError(
                    f"settings.{name}",
                    f"value {v!r} is out of range; allowed: "
                    f"integer >= {0 if name == 'record_every' else 1}",
                )
        if self.checkpoint_every < 0 or (
            self.checkpoint_every and self.n_ctrl % self.checkpoint_every
        ):
            raise ConfigError(
                "settings.checkpoint_every",
                f"value {self.checkpoint_every!r} must "
                f"be 0 or an integer dividing the {self.n_ctrl} control samples",
            )
        if self.record_every and self.n_ctrl % self.record_every:
            raise ConfigError(
                "settings.record_every",
                f"value {self.record_every} does not divide the {self.n_ctrl} control samples",
            )

    def _check_gradient_options(self) -> None:
        if not (isinstance(self.smooth, bool) or self.smooth == "straight-through"):
            raise ConfigError(
                "settings.smooth",
                f'value {self.smooth!r} is out of range; allowed: false, true, "straight-through"',
            )
        if self.truncate_gradient and not self.checkpoint_every:
            raise ConfigError(
                "settings.truncate_gradient", "needs checkpoint_every > 0 (the truncation window)"
            )


#: Fields that are numbers (int or float, never bool), flags (bool) and names (str).
_NUMBERS = (
    "T",
    "dt",
    "dt_ctrl",
    "max_distance",
    "stability_q",
    "max_position_error",
    "position_tolerance",
    "recovery_band",
)
_FLAGS = (
    "x64",
    "truncate_gradient",
    "disturbance",
    "noise",
    "stability",
    "guard_nonfinite",
    "failure_checks",
    "wind",
    "turbulence",
    "sensing",
    "actuation",
    "payload",
    "aero",
    "rotor_limit",
)
_CHOICES = ("controller", "reference", "aero_moment", "yaw", "start", "rates", "outer")
#: Largest time [s] (horizon, step) or distance [m] a setting may take: far inside float32.
MAX_TIME = 1e9
#: Most plant steps (T/dt) one run may take: 1e8 steps of one vehicle take minutes, and the
#: scan's sample counter alone is 4 bytes per control sample.
MAX_STEPS = 10**8


def _is_number(v) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, (bool, np.bool_))


def _is_multiple(a: float, b: float) -> bool:
    k = a / b
    return round(k) >= 1 and abs(k - round(k)) <= 1e-9 * max(1.0, k)
