"""Float64 runs are per call: no library function flips jax_enable_x64 for the process.

The rest of the suite runs with float64 enabled process-wide (conftest), which would hide a
float64 run that silently computes in float32, so these checks run in a fresh interpreter.
"""

import subprocess
import sys
import textwrap

SCRIPT = textwrap.dedent(
    """
    import jax, numpy as np
    from jaxquad import Params, Settings, simulate, simulate_batch
    from jaxquad.stability.criteria import contraction_ratio

    s64 = Settings(T=0.05, dt=1e-3, x64=True)
    one = simulate(Params(), s64)
    many = simulate_batch({"plant.m": np.array([0.9, 1.1])}, Params(), s64)
    r = contraction_ratio(np.array([1.5]), np.array([1.1]), dt=1e-3, t_max=20.0)
    f32 = simulate(Params(), Settings(T=0.05, dt=1e-3))
    print(jax.config.jax_enable_x64, one.metrics.z.ISE.dtype, many.final_state.z.dtype,
          r.dtype, f32.metrics.z.ISE.dtype, type(one.metrics.z.ISE).__module__)
    """
)


def test_float64_runs_leave_the_process_in_float32_and_return_float64_host_arrays():
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT], capture_output=True, text=True, check=True, timeout=600
    ).stdout.split()
    assert out == ["False", "float64", "float64", "float64", "float32", "numpy"]
