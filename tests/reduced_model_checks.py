"""Checks shared by the tests of the reduced models (roll-pitch-yaw and
free-floating): a smooth known torque, and the energy balance of a model's
forward dynamics integrated independently of Drake."""

import numpy as np
from scipy.integrate import solve_ivp


def SmoothTorque(t, n):
    """A smooth known torque (N m) on the n reduced coordinates."""
    k = np.arange(1, n + 1)
    return 2.0 * np.sin(0.7 * k * t + 0.3 * k) * np.exp(-0.1 * k)


def EnergyBalance(model, q0, v0, *, duration=2.0):
    """(|change of 1/2 v' M v - work|, final energy, work) along `model`'s
    forward dynamics under SmoothTorque, integrated by DOP853 with the work
    v' tau as an extra state."""
    n = model.num_reduced()

    def rhs(t, y):
        q, v = y[:n], y[n : 2 * n]
        tau = SmoothTorque(t, n)
        return np.concatenate([v, model.CalcForwardDynamics(q, v, tau), [v @ tau]])

    y0 = np.concatenate([q0, v0, [0.0]])
    solution = solve_ivp(
        rhs, (0.0, duration), y0, method="DOP853", rtol=1e-11, atol=1e-12
    )
    assert solution.success
    q, v, work = solution.y[:n, -1], solution.y[n : 2 * n, -1], solution.y[-1, -1]
    energy = 0.5 * v @ model.CalcMassMatrix(q) @ v
    energy0 = 0.5 * v0 @ model.CalcMassMatrix(q0) @ v0
    return abs(energy - energy0 - work), energy, work
