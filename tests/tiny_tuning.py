"""The tiny tuning spec the tuning tests share (0.3 s, 3 plants, z and phi gains): one set
of shapes, so the tests compile the tuner's functions for it once per process."""


def tiny_tune_raw(steps: int = 6, **tune) -> dict:
    """The spec as its TOML mapping; ``tune``: extra or changed ``[tune]`` entries."""
    return {
        "law": "equivalent",
        "reference": "attitude",
        "T": 0.3,
        "dt": 1e-3,
        "x64": True,
        "seed": 3,
        "tune": {
            "method": "gradient",  # the gradient loop's tests; the methods' own set theirs
            "channels": ["z", "phi"],
            "gains": ["lambda", "alpha"],
            "steps": steps,
            "learning_rate": 0.2,
            "statistic": "mean",
            "eps_start": 0.05,
            "eps_end": 0.01,
            "patience": 6,
            **tune,
        },
        "objective": {"z": {"ITAE": 1.0, "ISE": 1.0}, "phi": {"ITAE": 10.0}},
        "montecarlo": {
            "samples": 3,
            "fields": {"plant.m": {"dist": "uniform", "low": 0.8, "high": 1.2, "relative": True}},
        },
        "heldout": {"samples": 4, "seed": 9},
    }


#: The tiny tuning spec (TOML text) the comparison tests give every controller.
COMPARE_TUNE = """
reference = "attitude"
T = 0.2
dt = 1e-3
seed = 3
[tune]
method = "gradient"
steps = 1
[objective.z]
ITAE = 1.0
[montecarlo]
samples = 2
[montecarlo.fields]
"plant.m" = { dist = "uniform", low = 0.9, high = 1.1, relative = true }
[heldout]
samples = 2
"""


def stand_in_comparison(
    spec, result, devices=None, baselines=True, progress=None, seeds=1, sensitivity=True
):
    """A held-out comparison without the held-out runs (``compare``'s signature): the tests
    of the tuning folder, whose real comparison another test runs."""
    from jaxquad.runs import tune as tuning
    from jaxquad.spec.values import public_key

    gains = dict(zip(map(public_key, spec.keys), map(float, result.gains)))
    return tuning.Comparison(
        labels=["initial gains", "tuned gains"],
        gains={"initial gains": gains, "tuned gains": gains},
        heldout_objective=[2.0, 1.0],
        change_vs_initial=[0.0, -0.5],
        rollouts=[0, result.rollouts],
        stability_holds=None,
        random_search_wall_s=0.0,
        warnings=[],
    )


def interrupt_at(step: int):
    """A progress callback that raises KeyboardInterrupt at iteration ``step``'s line."""

    def progress(line):
        if line.startswith(f"step {step:3d} "):
            raise KeyboardInterrupt

    return progress
