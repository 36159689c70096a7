"""Gain tuning, returning data: the objective through the rollout, the optax loop, the
held-out comparison and its verdicts, the CMA-ES and TPE baselines, min-max tuning's
adversary, gains.toml and tuning.json. :func:`jaxquad.runs.tune.run_tuning` writes the folder."""
