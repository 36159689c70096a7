"""crazyflow (a JAX + MuJoCo drone simulator) on the same machine: a throughput reference.

Issue 5 is checked "side by side with crazyflow"; this runs crazyflow's own batched step at
the benchmark's rate and horizon so its number sits in the same table. It is NOT the same
loop: crazyflow flies a Crazyflie (quaternion state, ``first_principles`` model, its RK4)
under its Mellinger attitude controller tracking a constant attitude/thrust command; no
tracking indices are accumulated, and all worlds share one parameter set (crazyflow's
parameters are not batched per world, so it reads fewer arrays per step). What it
shares with the standard workload: N independent vehicles, 1 kHz controller and plant,
RK4, T seconds in one jitted ``lax.scan``, one CPU device per core (worlds sharded over a
mesh), time measured after compilation.

Needs crazyflow, which pulls in MuJoCo/MJX and gymnasium, so it lives in its own virtual
environment (``make bench-crazyflow`` builds ``.venv-crazyflow``; jax pinned to the
project's 0.10.1 there too). ``throughput.py --impl crazyflow`` runs this module in that
interpreter.
"""

from __future__ import annotations

import numpy as np


def make_sim(n: int):
    """A crazyflow Sim of n worlds, one drone each, 1 kHz plant and attitude controller, RK4,
    and the number of devices its worlds are sharded over (all when n divides evenly)."""
    import jax
    import jax.numpy as jnp
    from crazyflow.sim import Sim

    mesh = None
    if len(jax.devices()) > 1 and n % len(jax.devices()) == 0:
        from crazyflow.sim.sharding import WORLD_AXIS
        from jax.sharding import Mesh

        mesh = Mesh(np.array(jax.devices()), (WORLD_AXIS,))
    sim = Sim(
        n_worlds=n,
        n_drones=1,
        dynamics="first_principles",
        control="attitude",
        integrator="rk4",
        freq=1000,
        attitude_freq=1000,
        device="cpu",
        mesh=mesh,
    )
    hover = float(np.asarray(sim.data.params.mass).ravel()[0]) * 9.81
    cmd = np.zeros((n, 1, 4), np.float32)
    cmd[..., 0] = 0.05  # small roll set-point [rad]
    cmd[..., 3] = hover  # collective thrust [N]
    sim.attitude_control(jnp.asarray(cmd, sim.data.states.pos.dtype))
    return sim, (len(jax.devices()) if mesh is not None else 1)


def run(sim, steps: int):
    """Advance every world ``steps`` plant steps; returns the positions (to block on)."""
    sim.step(steps)
    return sim.data.states.pos
