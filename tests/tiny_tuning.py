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
            "validation_plants": 3,  # the training batch's shape: its programs shared
            **tune,
        },
        "objective": {"z": {"ITAE": 1.0, "ISE": 1.0}, "phi": {"ITAE": 10.0}},
        "montecarlo": {
            "samples": 3,
            "fields": {"plant.m": {"dist": "uniform", "low": 0.8, "high": 1.2, "relative": True}},
        },
        "heldout": {"samples": 4, "seed": 9},
    }


#: The tiny tuning spec (TOML text) the comparison tests give every controller: how to tune
#: only (the plants, reference and horizon are the comparison's population's); its seeds
#: (13, held out 14, validation 15, resampled 1013 + k) are not the populations' 5. One
#: generation of sep-CMA-ES (true law only: no gradient program to compile) on z's two gains
#: and one plant, so that its random searches (10x its 6 rollouts) and its held-out scoring
#: fit one compiled batch shape (64 rows on 4 devices).
COMPARE_TUNE = """
seed = 13
[tune]
method = "sep-cmaes"
channels = ["z"]
global_rollouts = 6
steps = 1
validation_plants = 2
[objective.z]
ITAE = 1.0
[montecarlo]
samples = 1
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
