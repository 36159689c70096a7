"""The plant's vector field and RK4: against scipy, convergence order, hover equilibrium."""

import jax
import jax.numpy as jnp
import numpy as np
from scipy.integrate import solve_ivp

from jaxquad.physics.dynamics import rk4_step, vector_field
from jaxquad.physics.params import Params
from jaxquad.physics.state import Input, State, as_array
from jaxquad.physics.vehicle import Plant
from jaxquad.sim.batch import simulate
from jaxquad.sim.settings import Settings

PLANT = Plant()


def _rhs(aero="signed"):
    f = jax.jit(lambda s, u: as_state_array(vector_field(0.0, State(*s), Input(*u), PLANT, aero)))
    return lambda t, s, u: np.asarray(f(jnp.asarray(s), jnp.asarray(u)))


def as_state_array(tree):
    return jnp.stack(list(tree))


def test_rk4_matches_solve_ivp_on_the_closed_loop_zoh_inputs():
    # Closed-loop run; its recorded inputs are then replayed, interval by interval, through
    # scipy's adaptive integrator at tight tolerance.
    settings = Settings(T=1.0, dt=1e-3, x64=True, record_every=1)
    traj = simulate(Params(), settings).trajectory
    s_ours = as_array(traj.s)
    rotors = as_array(traj.w)
    u = as_array(traj.u)
    wr = rotors[:, 0] - rotors[:, 1] + rotors[:, 2] - rotors[:, 3]
    rhs = _rhs()
    s = s_ours[0].copy()
    worst = 0.0
    scale = np.maximum(np.abs(s_ours).max(axis=0), 1e-3)
    for k in range(len(traj.t) - 1):
        uk = np.r_[u[k], wr[k]]
        sol = solve_ivp(rhs, (0.0, 1e-3), s, args=(uk,), method="DOP853", rtol=1e-13, atol=1e-15)
        s = sol.y[:, -1]
        # scipy's own trajectory (never reset to ours) against ours at every t_{k+1}
        worst = max(worst, float(np.max(np.abs(s - s_ours[k + 1]) / scale)))
    assert worst <= 1e-8, worst


def test_rk4_global_error_has_order_four():
    u = Input(0.5 * 9.81 * 1.2, 2e-3, -1e-3, 5e-4, 30.0)
    s0 = State(phi=0.1, theta=-0.05, dphi=0.3, dtheta=-0.2, dpsi=0.4, dz=0.5)

    @jax.jit
    def integrate(dt, n):
        def body(_, s):
            return rk4_step(vector_field, 0.0, s, u, PLANT, dt)

        return jax.lax.fori_loop(0, n, body, s0)

    T = 2.0
    rhs = _rhs()
    exact = solve_ivp(
        rhs, (0, T), np.array(s0), args=(np.array(u),), method="DOP853", rtol=1e-13, atol=1e-14
    ).y[:, -1]
    steps = np.array([0.1, 0.05, 0.025, 0.0125])
    errs = [np.max(np.abs(np.array(integrate(h, int(round(T / h)))) - exact)) for h in steps]
    slope = np.polyfit(np.log(steps), np.log(errs), 1)[0]
    assert 3.5 <= slope <= 4.5, (slope, errs)


def test_hover_thrust_gives_zero_acceleration_when_level():
    p = PLANT
    ds = vector_field(0.0, State(z=3.0, psi=0.7), Input(p.m * p.g, 0.0, 0.0, 0.0, 0.0), p)
    assert np.allclose(np.array(ds), 0.0, atol=1e-15)


def test_paper_aero_moment_pushes_one_way_signed_opposes_motion():
    p = PLANT
    zero = Input(0.0, 0.0, 0.0, 0.0, 0.0)
    for rate in (2.0, -2.0):
        signed = vector_field(0.0, State(dphi=rate), zero, p, "signed").dphi
        paper = vector_field(0.0, State(dphi=rate), zero, p, "paper").dphi
        assert np.sign(signed) == -np.sign(rate)
        assert paper == -p.k4 / p.Ixx * rate**2
