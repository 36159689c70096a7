"""What a tuning run is and what it found, as data: :func:`tune_identity` (the manifest's
identity of a tuning folder) and ``tuning.json`` (:func:`save_tuning`, :func:`load_tuning`:
the optimiser's result and the held-out comparison, from which the report is redrawn)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np

from jaxquad.spec.tune import TuneSpec
from jaxquad.store.provenance import package_version
from jaxquad.tuning.heldout import Comparison
from jaxquad.tuning.loop import TuneResult
from jaxquad.tuning.study import json_default


def tune_identity(spec: TuneSpec, baselines: bool | str = True, flags=None, seeds: int = 1) -> dict:
    """What a tuning folder's run is: the spec's content with its controller, every file it
    reads (the training plants' parameters resolved, gains_file included), the options, the
    objective, the held-out plants, the baselines, the run flags and jaxquad's version (the
    path is not compared).

    ``spec`` is the spec as read (not :func:`~jaxquad.spec.tune_run.apply_flags`'s);
    ``baselines``: True / ``"all"``, False / ``"none"`` or ``"cmaes"``; ``flags``: a
    :class:`~jaxquad.spec.tune_run.RunFlags`. Only the flags whose value differs from the
    spec's enter the digest (and the identity's ``flags``), so a run without them keeps the
    identity it had before the flags existed, and ``--steps 3`` is another run; ``seeds``
    (``--seeds``, the seeds of every stochastic search) likewise enters only when not 1."""
    from jaxquad.spec.tune_run import run_flags
    from jaxquad.store.manifest import digest

    if flags is None:
        flags = run_flags(spec, baselines=baselines)
    changed = flags.identity(spec)
    if seeds != 1:
        changed = {**changed, "seeds": int(seeds)}
    parts = [
        spec.sweep.digest(),
        options_identity(spec.options),
        spec.weights,
        spec.heldout_samples,
        spec.heldout_seed,
        flags.digest_part,
    ]
    out = {
        "spec": spec.sweep.name,
        "spec_path": spec.sweep.path,
        "controller": spec.settings.controller,
        "spec_sha256": digest(*parts, *([changed] if changed else [])),
        "jaxquad": package_version("jaxquad"),
    }
    if changed:
        out["flags"] = changed
    return out


#: The ``[tune]`` method options at the single-start gradient's values: left out of the
#: identity there, so that a gradient tuning's folder identity does not depend on options
#: the gradient loop never reads.
METHOD_OPTIONS = {
    "method": "gradient",
    "starts": 8,
    "global_rollouts": 12_800,
    "global_patience": 30,
    "sensitivities": "reverse",
}


def options_identity(options) -> str:
    """The ``[tune]`` options as the identity reads them: their repr, without the method
    options (:data:`METHOD_OPTIONS`) when the method is the single-start gradient and
    they hold those values."""
    # outer_gains, None unless the outer loop is tuned: absent from the identity then, so
    # that a tuning of the inner loops keeps the identity it had before the option existed
    text = repr(options).replace(" outer_gains=None,", "")
    values = {k: getattr(options, k) for k in METHOD_OPTIONS}
    if values != METHOD_OPTIONS:
        return text
    tail = ", " + ", ".join(f"{k}={v!r}" for k, v in values.items())
    return text.replace(tail, "")


def save_tuning(path: str, result: TuneResult, comparison: Comparison) -> None:
    """``tuning.json``: the optimiser's result and the held-out comparison, as data."""
    data = {
        "result": dataclasses.asdict(result),
        "gains_dtype": str(np.asarray(result.gains).dtype),
        "comparison": dataclasses.asdict(comparison),
    }
    with open(path, "w") as fh:
        json.dump(data, fh, default=json_default)


def load_tuning(path: str) -> tuple[TuneResult, Comparison]:
    """What :func:`save_tuning` wrote."""
    from jaxquad.tuning.adversary import Round

    with open(path) as fh:
        data = json.load(fh)
    r = data["result"]
    rounds = [
        Round(
            **{
                **d,
                "seeds": np.asarray(d["seeds"]),
                "seed_J": np.asarray(d["seed_J"]),
                "found": {k: np.asarray(v) for k, v in d["found"].items()},
                "found_J": np.asarray(d["found_J"]),
            }
        )
        for d in r.pop("rounds")
    ]
    gains = np.asarray(r.pop("gains"), dtype=data["gains_dtype"])
    return TuneResult(**r, gains=gains, rounds=rounds), Comparison(**data["comparison"])
