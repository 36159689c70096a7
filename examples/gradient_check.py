# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # A gradient through a rollout, checked against finite differences
#
# `jaxquad.sim.closed_loop.rollout` is a pure function of the parameter tree, so `jax.grad`
# differentiates an index of a whole flight with respect to any leaf. The true
# super-twisting law has a `sign` in it, whose derivative is zero almost everywhere;
# `Settings(smooth=True)` flies the smooth surrogate (`tanh` of width `eps`) that the
# gradient tuner uses. In float64 (`x64=True`) a central difference of the same function
# must agree with the reverse-mode gradient to many digits: this example measures how many.
#
# Sizes: `JAXQUAD_EXAMPLE_SMALL=1` (CI) flies 0.5 s instead of 2 s.

# %%
import os

import jax
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from jaxquad import Params, Settings, float64, with_values
from jaxquad.sim.closed_loop import rollout

SMALL = os.environ.get("JAXQUAD_EXAMPLE_SMALL") == "1"
OUT = os.environ.get("JAXQUAD_EXAMPLE_OUT", "runs/examples")
os.makedirs(OUT, exist_ok=True)
settings = Settings(T=0.5 if SMALL else 2.0, dt=1e-3, smooth=True, x64=True)

# %% [markdown]
# The function: the altitude channel's integral of squared error (`z.ISE`) as a function of
# the altitude gains lambda and alpha, everything else at the paper's values.

# %%
with float64(True):
    base = with_values(Params(), {"gains.z.lambda": 60.0, "gains.z.alpha": 1.0})

    def z_ise(lam, alpha):
        params = with_values(base, {"gains.z.lambda": lam, "gains.z.alpha": alpha})
        return rollout(params, settings).metrics.z.ISE

    value_and_grad = jax.jit(jax.value_and_grad(z_ise, argnums=(0, 1)))
    f = jax.jit(z_ise)
    lam0, alpha0 = np.float64(60.0), np.float64(1.0)
    value, (d_lam, d_alpha) = value_and_grad(lam0, alpha0)
    print(f"z.ISE = {float(value):.6e}")
    print(f"d z.ISE / d lambda = {float(d_lam):+.10e}   (jax.grad)")
    print(f"d z.ISE / d alpha  = {float(d_alpha):+.10e}   (jax.grad)")

# %% [markdown]
# Central differences `(f(x + h) - f(x - h)) / 2h` over a range of steps h: the error falls
# as h^2 (truncation) until round-off, growing as 1/h, takes over.

# %%
with float64(True):
    steps = np.logspace(-7, -1, 7 if SMALL else 13)
    rel_err = []
    for h in steps:
        fd = (f(lam0 + h * lam0, alpha0) - f(lam0 - h * lam0, alpha0)) / (2 * h * lam0)
        rel_err.append(abs(float(fd) - float(d_lam)) / abs(float(d_lam)))
    best = int(np.argmin(rel_err))
    print(
        f"best central difference: relative step {steps[best]:.0e}, "
        f"relative error {rel_err[best]:.1e} against jax.grad"
    )
    assert rel_err[best] < 1e-6, "the gradient and the finite difference disagree"
    alpha_err = []
    for h in steps[max(best - 1, 0) : best + 2] * alpha0:
        fd_alpha = (f(lam0, alpha0 + h) - f(lam0, alpha0 - h)) / (2 * h)
        alpha_err.append(abs(float(fd_alpha) - float(d_alpha)) / abs(float(d_alpha)))
    alpha_err = min(alpha_err)
    print(f"alpha, relative steps around the same one: relative error {alpha_err:.1e}")
    assert alpha_err < 1e-6, "the gradient and the finite difference disagree"

# %%
fig, ax = plt.subplots(figsize=(5.5, 3.5))
ax.loglog(steps, rel_err, "o-")
ax.set_xlabel("relative step h / lambda")
ax.set_ylabel("|central difference - jax.grad| / |jax.grad|")
ax.set_title("d z.ISE / d lambda: reverse mode against finite differences", fontsize=9)
ax.grid(True, which="both", alpha=0.3)
fig.tight_layout()
fig.savefig(os.path.join(OUT, "gradient_check.png"), dpi=110)
