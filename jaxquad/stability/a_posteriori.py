"""Stability condition (3.4), corrected (SPEC 10), evaluated per variant a posteriori.

For each channel the closed loop is ``dsigma = h + k v`` (SPEC 6); the controller's
``closed_loop`` says what h and k are (:mod:`jaxquad.control.base`):

* ``law = "paper"``: k = |gu| and h = h of the plant (SPEC 5);
* ``law = "equivalent"``: k = k_eff = gu_plant / gu_model and h = h_eff = h_plant - k h_model,
  with h_model evaluated, as the controller does, with the residual rotor speed of the
  previous control interval (SPEC 7), and h_plant with the one applied now.

Assumptions (3.2, corrected): |dh| + U_M |dk| <= C, 0 < K_m <= k <= K_M, |h/k| < q U_M,
0 < q < 1. Sufficient condition (3.4, corrected):

    K_m alpha > C   and   lambda > lambda_min = sqrt(2 / (K_m alpha - C)) (K_m alpha + C) K_M (1 + q) / (K_m^2 (1 - q))

**A posteriori** bounds (this module): h, k and their total time derivatives
dh/dt = dh/dt|_s + grad_s h . f(t, s, u) are evaluated at every control sample along the
simulated trajectory by forward-mode AD along the flow (``jax.jvp`` with tangent
(1, f)), never by differencing samples; the input and Wr are held (ZOH) over the interval, so
their derivative is zero there. The maxima and minima over the run live in the scan carry:
max |dh|, max |dk|, max |h/k|, min k, max k. Evidence for that run, not a proof. Because the
maxima of |dh| and |dk| are taken separately, C = max|dh| + U_M max|dk| bounds the true
max(|dh| + U_M |dk|) from above (conservative, so a "holds" stays sufficient).

U_M: the channel's ``u_max`` when finite (then q = max|h/k| / U_M, which must be < 1);
otherwise the smallest U_M that satisfies |h/k| < q U_M for the chosen q
(``Settings.stability_q``, default 0.5): U_M = max|h/k| / q.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxquad.control.registry import make_controller
from jaxquad.control.super_twisting import Affine, affine_terms
from jaxquad.physics.dynamics import vector_field
from jaxquad.physics.params import Params
from jaxquad.physics.state import Channels, Input, State
from jaxquad.references.angles import with_derivatives


class StabilityAccumulator(NamedTuple):
    """Running extrema of one channel along the run."""

    max_dh: float
    max_dk: float
    max_h_over_k: float
    min_k: float
    max_k: float


def init_accumulator(dtype) -> StabilityAccumulator:
    zero = jnp.zeros((), dtype)
    return StabilityAccumulator(zero, zero, zero, jnp.full((), jnp.inf, dtype), zero)


def loop_terms(
    controller,
    t,
    s: State,
    Wr_now,
    Wr_prev,
    params: Params,
    reference,
    aero_moment: str,
    z=(),
    external=None,
) -> tuple[Channels, Channels]:
    """(h, k) of each channel at time t and state s (see the module docstring).

    Args:
        controller: the controller (:mod:`jaxquad.control.base`; its ``closed_loop`` says
            what h and k are for its law), or its registered name (``"equivalent"``).
        reference: a reference name, or a function ``(t, s, z) -> (r, dr, ddr)`` (position
            references: the inner references depend on the state and the command filter z).
        external: the environment's wrench function ``(t, s) -> Wrench``, or None.
    """
    if isinstance(controller, str):
        controller = make_controller(controller, aero_moment)
    if isinstance(reference, str):
        r, dr, ddr = with_derivatives(reference, t, params.ref)
    else:
        r, dr, ddr = reference(t, s, z)
    c = controller.slopes(controller.gains(params))
    hp, gp = affine_terms(s, Wr_now, dr, ddr, c, params.plant, aero_moment)
    if external is not None:  # the plant's h carries the external accelerations too
        p, w = params.plant, external(t, s)
        hp = Channels(
            hp.z - w.fz / p.m, hp.phi - w.tx / p.Ixx, hp.theta - w.ty / p.Iyy, hp.psi - w.tz / p.Izz
        )

    def model_terms():
        return affine_terms(s, Wr_prev, dr, ddr, c, params.model, aero_moment)

    return controller.closed_loop(Affine(hp, gp), model_terms)


def update(
    acc: Channels,
    controller,
    t,
    s: State,
    inp: Input,
    Wr_prev,
    params: Params,
    references,
    z,
    dz,
    aero_moment: str,
    alive,
    external=None,
) -> Channels:
    """Fold one control sample's h, k, dh/dt, dk/dt into the accumulators.

    Args:
        references: ``(t, s, z) -> (r, dr, ddr)``; z, dz: extra states the references depend
            on (the command filter of position references) and their time derivative.
    """
    ds = vector_field(t, s, inp, params.plant, aero_moment, external)

    def terms(tt, ss, zz):
        return loop_terms(
            controller, tt, ss, inp.Wr, Wr_prev, params, references, aero_moment, zz, external
        )

    (h, k), (dh, dk) = jax.jvp(terms, (t, s, z), (jnp.ones_like(t), ds, dz))
    out = []
    for a, hi, ki, dhi, dki in zip(acc, h, k, dh, dk):
        upd = StabilityAccumulator(
            jnp.maximum(a.max_dh, jnp.abs(dhi)),
            jnp.maximum(a.max_dk, jnp.abs(dki)),
            jnp.maximum(a.max_h_over_k, jnp.abs(hi / ki)),
            jnp.minimum(a.min_k, ki),
            jnp.maximum(a.max_k, ki),
        )
        out.append(jax.tree.map(lambda n, o: jnp.where(alive, n, o), upd, a))
    return Channels(*out)


def condition(max_dh, max_dk, max_h_over_k, K_m, K_M, lam, alpha, u_max, q: float = 0.5) -> dict:
    """Evaluate (3.4) from the run's extrema (numpy, float64, elementwise).

    The formulas are :mod:`jaxquad.stability.condition`'s; here U_M is the channel's u_max
    wherever it is finite (a u_max <= 0 gives q = NaN, so the condition fails), and the table
    reports lambda_min = inf where K_m alpha <= C.

    Returns a dict of arrays: C, K_m, K_M, q, U_M, lambda_min, holds, lambda_margin
    (lambda / lambda_min) and alpha_margin (K_m alpha / C).
    """
    from jaxquad.stability import condition as formulas

    max_dh, max_dk, hk, K_m, K_M, lam, alpha, u_max = map(
        lambda v: np.asarray(v, float), (max_dh, max_dk, max_h_over_k, K_m, K_M, lam, alpha, u_max)
    )
    finite = np.isfinite(u_max)
    U_M, q_used = formulas.input_bound(hk, u_max, np.where(u_max > 0, u_max, np.nan), finite, q, np)
    with np.errstate(invalid="ignore", divide="ignore"):
        C = formulas.perturbation_bound(max_dh, max_dk, U_M, np)
        drive = K_m * alpha
        gap = drive - C
        lam_min = np.where(
            gap > 0, formulas.lambda_min(drive, C, gap, K_M, K_m, q_used, np), np.inf
        )
        holds = (K_m > 0) & (q_used < 1) & (gap > 0) & (lam > lam_min)
        return {
            "C": C,
            "K_m": K_m,
            "K_M": K_M,
            "q": q_used,
            "U_M": U_M,
            "lambda_min": lam_min,
            "holds": holds,
            "lambda_margin": lam / lam_min,
            "alpha_margin": np.where(C > 0, drive / C, np.inf),
        }
