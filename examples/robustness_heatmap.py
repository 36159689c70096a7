# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # A robustness heatmap from Python
#
# Where does the default controller (`st-equivalent`, Table I gains) still hold altitude?
# One call of `simulate_batch` flies every (mass, vertical force) pair of a grid at once:
# the controller is designed for the nominal 0.5 kg vehicle and flown on heavier and
# lighter ones, under a sinusoidal vertical force of growing amplitude. The colour is the
# altitude channel's integral of squared error `z.ISE`; a cross marks a vehicle that
# diverged.
#
# Sizes: `JAXQUAD_EXAMPLE_SMALL=1` (CI) flies an 8 x 8 grid instead of 24 x 24.

# %%
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from jaxquad import Settings, simulate_batch

n = 8 if os.environ.get("JAXQUAD_EXAMPLE_SMALL") == "1" else 24
OUT = os.environ.get("JAXQUAD_EXAMPLE_OUT", "runs/examples")
os.makedirs(OUT, exist_ok=True)

# %% [markdown]
# The dozen lines: the grid, the batch, the figure.

# %%
mass, force = np.meshgrid(np.linspace(0.25, 1.5, n), np.linspace(0.0, 12.0, n), indexing="ij")
grid = {"plant.m": mass.ravel(), "disturbance.fz.amp": force.ravel()}
grid["disturbance.fz.freq"] = np.full(mass.size, 1.0)  # Hz
batch = simulate_batch(grid, settings=Settings(T=3.0, reference="hover"))
ise = np.asarray(batch.metrics.z.ISE).reshape(n, n)
diverged = np.asarray(batch.diverged).reshape(n, n)

fig, ax = plt.subplots(figsize=(6, 4.2))
mesh = ax.pcolormesh(mass, force, np.log10(ise), shading="nearest", cmap="viridis")
ax.plot(mass[diverged], force[diverged], "x", color="red", label="diverged")
ax.set(xlabel="plant.m [kg] (model: 0.5 kg)", ylabel="disturbance.fz.amp [N] at 1 Hz")
fig.colorbar(mesh, label="log10 z.ISE [m^2 s]")
fig.savefig(os.path.join(OUT, "robustness_heatmap.png"), dpi=110, bbox_inches="tight")

# %% [markdown]
# What the table says, computed from it:

# %%
print(f"{mass.size} vehicles flown, {int(diverged.sum())} diverged")
worst = np.unravel_index(np.argmax(np.where(diverged, -np.inf, ise)), ise.shape)
print(
    f"largest z.ISE of those that did not diverge: {ise[worst]:.3g} m^2 s "
    f"at m = {mass[worst]:.3g} kg, force amplitude {force[worst]:.3g} N"
)
print(f"nominal vehicle, no force: z.ISE = {ise[np.argmin(abs(mass[:, 0] - 0.5)), 0]:.3g} m^2 s")
