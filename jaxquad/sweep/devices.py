"""Devices and hosts of a sweep: the batch axis of each chunk is sharded over ``devices``
local devices on a one-axis mesh; under ``jax.distributed`` the processes meet at barriers."""

from __future__ import annotations

import numpy as np

from jaxquad.errors import ConfigError


def batch_sharding(devices: int | None):
    """NamedSharding of the batch axis over the first ``devices`` local devices (None: 1)."""
    import jax
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    local = jax.local_devices()
    n = len(local) if devices is None else devices
    if n < 1 or n > len(local):
        raise ConfigError(
            "--devices", f"value {n} is out of range; allowed: 1..{len(local)} (local devices)"
        )
    if n == 1:
        return None, 1
    mesh = Mesh(np.array(local[:n]), ("batch",), axis_types=(jax.sharding.AxisType.Auto,))
    return NamedSharding(mesh, PartitionSpec("batch")), n


def barrier(name: str) -> None:
    """Wait for every process under ``jax.distributed`` (a no-op in a single process)."""
    import jax

    if jax.process_count() > 1:
        from jax.experimental import multihost_utils

        multihost_utils.sync_global_devices(name)
