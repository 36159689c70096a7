"""Where a result came from: the package versions, the resolved settings, the gains used.

Recorded in a sweep's ``summary.md`` and in the ``jaxquad`` entry of ``results.parquet``'s
metadata (``pd.read_parquet(path).attrs["jaxquad"]``, a JSON string), so that a table found
months later says how to make it again.
"""

from __future__ import annotations

import dataclasses
import json
import math
from importlib import metadata

from jaxquad.physics.param_base import leaf_paths, public_name
from jaxquad.physics.param_keys import get as get_leaf


def package_version(name: str) -> str:
    """The installed version of a distribution (``"unknown"`` when it is not installed)."""
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return "unknown"


def gains_of(params) -> dict[str, float]:
    """The gains of a parameter tree as ``{public key: value}`` (``gains.z.lambda``: 60.0)."""
    keys = [k for k in leaf_paths(params) if k.startswith("gains.")]
    return {public_name(k): float(get_leaf(params, k)) for k in keys}


def _json_number(v):
    return repr(v) if isinstance(v, float) and not math.isfinite(v) else v


def provenance(spec) -> dict:
    """What made a sweep's table: versions, the spec (path, sha256, gains_file), the resolved
    settings and the base gains every variant starts from (a varied gain overrides its own)."""
    source = json.loads(spec.source)
    out = {
        "jaxquad": package_version("jaxquad"),
        "jax": package_version("jax"),
        "spec": spec.path,
        "spec_sha256": spec.digest(),
        "gains_file": source.get("gains_file"),
        "settings": {k: _json_number(v) for k, v in dataclasses.asdict(spec.settings).items()},
        "gains": {k: _json_number(v) for k, v in gains_of(spec.base).items()},
    }
    vehicle = getattr(spec, "vehicle", "paper")
    if vehicle != "paper":  # recorded off the default only: the paper's tables read as before
        out["vehicle"] = vehicle
    return out
