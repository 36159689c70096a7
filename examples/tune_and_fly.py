# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # Tuning lambda and alpha, then flying the result
#
# A tuning spec is a sweep spec (the training plants in `[montecarlo]`) plus `[tune]` and the
# `[objective]` weights; here it is a Python dict, parsed by `parse_tune_spec` exactly as
# `jaxquad tune` parses a TOML file. The search is the default method, `sep-cmaes`
# (separable CMA-ES, every candidate flown with the true law on the training plants), given
# a small budget. Then the tuned gains fly plants the tuner never saw, beside the initial
# (Table I) gains.
#
# Sizes: `JAXQUAD_EXAMPLE_SMALL=1` (CI) gives the search 96 rollouts on 4 plants over 1 s;
# the figure below is the full size, 1,600 rollouts on 8 plants over 2 s.

# %%
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from jaxquad import Params, Settings, simulate, simulate_batch, with_values
from jaxquad.paired import mean, paired_ratio
from jaxquad.spec.tune import parse_tune_spec
from jaxquad.tuning.loop import tune

SMALL = os.environ.get("JAXQUAD_EXAMPLE_SMALL") == "1"
OUT = os.environ.get("JAXQUAD_EXAMPLE_OUT", "runs/examples")
os.makedirs(OUT, exist_ok=True)
T = 1.0 if SMALL else 2.0

# %% [markdown]
# The spec: the altitude channel's lambda and alpha, mean of ITAE plus a little chattering
# over plants whose mass is within +/-30 % of the model's.

# %%
spec = parse_tune_spec(
    {
        "law": "equivalent",
        "reference": "attitude",
        "T": T,
        "seed": 5,
        "tune": {
            "method": "sep-cmaes",
            "channels": ["z"],
            "gains": ["lambda", "alpha"],
            "statistic": "mean",
            "global_rollouts": 96 if SMALL else 1600,
        },
        "objective": {"z": {"ITAE": 1.0, "chattering": 1e-5}},
        "montecarlo": {
            "samples": 4 if SMALL else 8,
            "fields": {"plant.m": {"dist": "uniform", "low": 0.7, "high": 1.3, "relative": True}},
        },
    },
    "tune_example.toml",
)
result = tune(spec, progress=None)
tuned = dict(zip(result.keys, (float(g) for g in result.gains)))
print(f"{result.rollouts} rollouts in {result.wall_s:.1f} s")
print("tuned gains:", {k: round(v, 4) for k, v in tuned.items()})

# %% [markdown]
# Held-out plants: 64 new masses in the same range, flown with the initial and the tuned
# gains (`simulate_batch` over `plant.m`, the gains as fixed leaves of `params`), and
# the ratio of their means with a bootstrap interval paired over the plants
# (`jaxquad.paired`, as every report's comparisons).

# %%
rng = np.random.default_rng(2027)
masses = 0.5 * rng.uniform(0.7, 1.3, 64)
settings = Settings(T=T, reference="attitude")
scores = {}
for label, params in (("Table I", Params()), ("tuned", with_values(Params(), tuned))):
    batch = simulate_batch({"plant.m": masses}, params=params, settings=settings)
    z = batch.metrics.z
    scores[label] = np.asarray(z.ITAE) + 1e-5 * np.asarray(z.chattering)
    print(
        f"{label:8s} held-out objective: mean {scores[label].mean():.4g}, "
        f"worst {scores[label].max():.4g}"
    )
paired = paired_ratio(scores["tuned"], scores["Table I"], mean, "mean", baseline="Table I")
print(f"tuned / Table I, paired over the 64 plants: {paired.text()}")

# %% [markdown]
# Left: each held-out plant's objective with both gain sets. Right: one flight of each on
# the heaviest held-out plant, the altitude error against time.

# %%
heavy = {"plant.m": float(masses.max())}
recorded = Settings(T=T, reference="attitude", record_every=5)
fig, (left, right) = plt.subplots(1, 2, figsize=(9, 3.5))
order = np.argsort(masses)
for label, gains in (("Table I", {}), ("tuned", tuned)):
    left.plot(masses[order], scores[label][order], ".-", label=label)
    run = simulate(with_values(Params(), {**heavy, **gains}), recorded).trajectory
    right.plot(np.asarray(run.t), np.asarray(run.r.z) - np.asarray(run.s.z), label=label)
left.set(xlabel="plant.m [kg]", ylabel="z.ITAE + 1e-5 z.chattering", title="held-out plants")
right.set(xlabel="t [s]", ylabel="z_ref - z [m]", title=f"m = {heavy['plant.m']:.3f} kg")
for ax in (left, right):
    ax.legend()
    ax.grid(alpha=0.3)
fig.tight_layout()
fig.savefig(os.path.join(OUT, "tune_and_fly.png"), dpi=110)
