"""The formulas of condition (3.4), corrected (SPEC 10), written once.

For one channel with bounds C on |dh| + U_M |dk|, 0 < K_m <= k <= K_M and |h/k| < q U_M::

    K_m alpha > C   and   lambda > lambda_min = sqrt(2 / (K_m alpha - C)) (K_m alpha + C) K_M (1 + q) / (K_m^2 (1 - q))

Two users evaluate them: :func:`jaxquad.stability.a_posteriori.condition` (numpy, float64:
the table columns of sweeps, the a-priori bounds) and
:func:`jaxquad.tuning.objective.stability_deficit` (jax.numpy, in the differentiated
tuning objective). Each function here takes the array namespace ``xp`` (``numpy`` or
``jax.numpy``) and applies exactly the operations written, in that order, elementwise, so that
numpy callers keep their float64 numpy arithmetic and the jax caller its trace. The callers
keep their own handling of the edge cases (no bounds recorded, u_max not finite or not
positive, q at or above 1), which differs on purpose: a table reports them, a penalty must
stay finite and differentiable.
"""

from __future__ import annotations


def input_bound(max_h_over_k, u_max, u_div, finite, q, xp):
    """U_M and the q it implies.

    Args:
        max_h_over_k: max |h/k| along the run (units of the control input v).
        u_max: the channel's saturation bound U_M where ``finite``.
        u_div: the divisor for q where ``finite`` (u_max, or a caller's safe stand-in).
        finite: where U_M is the channel's ``u_max`` (else the smallest U_M for ``q``).
        q: the q used where U_M is not given (python float in (0, 1)).
        xp: ``numpy`` or ``jax.numpy``.

    Returns:
        (U_M, q_used): U_M = u_max, q = max|h/k| / u_max where finite; U_M = max|h/k| / q,
        q elsewhere. Arrays broadcast over the inputs.
    """
    U_M = xp.where(finite, u_max, max_h_over_k / q)
    q_used = xp.where(finite, max_h_over_k / u_div, q)
    return U_M, q_used


def perturbation_bound(max_dh, max_dk, U_M, xp):
    """C = max|dh| + U_M max|dk| (the U_M term only where max|dk| > 0, so that an infinite
    U_M with k constant gives no NaN); units of dsigma/dt per second."""
    return max_dh + xp.where(max_dk > 0, U_M * max_dk, 0.0)


def lambda_min(drive, C, gap, K_M, K_m, q, xp):
    """lambda_min of (3.4) where ``gap`` > 0 (elsewhere a finite stand-in, evaluated with
    gap = 1: callers mask it).

    Args:
        drive: K_m alpha. C: :func:`perturbation_bound`. gap: drive - C.
        K_M, K_m: bounds of k (K_m > 0). q: the q of :func:`input_bound` (< 1).
        xp: ``numpy`` or ``jax.numpy``.
    """
    return (
        xp.sqrt(2.0 / xp.where(gap > 0, gap, 1.0))
        * (drive + C)
        * K_M
        * (1 + q)
        / (K_m**2 * (1 - q))
    )
