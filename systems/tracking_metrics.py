"""Tracking-error metrics as accurate as the trajectory itself: the paper's IAE
and ITAE (Tables II, III) integrated as continuous states with the simulation,
and settling times located on the cubic Hermite interpolant of the logged
(q_e, v_e = q_e') between integrator steps.

(Witness functions could locate threshold crossings during the simulation, but a
steady-state error that oscillates around a threshold then costs an isolated
event, tens of steps, per crossing.)"""

import numpy as np
from pydrake.symbolic import MakeVectorVariable, Variable
from pydrake.symbolic import abs as symbolic_abs
from pydrake.systems.framework import (
    Context,
    Diagram,
    DiagramBuilder,
    InputPort,
    OutputPort,
)
from pydrake.systems.primitives import Multiplexer, SymbolicVectorSystem

from systems.arguments import IsFiniteNumber

__all__ = ["TrackingMetrics", "CalcSettlingTime"]


class TrackingMetrics(Diagram):
    """Integrates, from the start time t0, per coordinate i:

        IAE_q,i  = int |q_e,i| dt,      IAE_v,i  = int |v_e,i| dt,
        ITAE_q,i = int t |q_e,i| dt,    ITAE_v,i = int t |v_e,i| dt,

    (t measured from t0), with q_e = q - q_d, v_e = v - v_d; the continuous state is
    [IAE_q; IAE_v; ITAE_q; ITAE_v] (4n).

    The integrands are evaluated at every stage of every integrator step, so
    they are a Drake `SymbolicVectorSystem` (evaluated in C++, the same IEEE
    operations as numpy's q - q_d, abs and (t - t0) * |e|) behind a
    Multiplexer, not a Python LeafSystem.

    .. pydrake_system::

        name: TrackingMetrics
        input_ports:
        - q
        - v
        - q_d
        - v_d
        output_ports:
        - integrals
    """

    def __init__(self, *, size: int, start_time: float = 0.0):
        super().__init__()
        if not (isinstance(size, int) and not isinstance(size, bool) and size > 0):
            raise ValueError(f"size={size!r} must be a positive integer")
        if not IsFiniteNumber(start_time):
            raise ValueError(f"start_time={start_time!r} must be a finite number")
        n = size
        self._n = n
        self._start_time = float(start_time)
        t = Variable("t")
        x = MakeVectorVariable(4 * n, "integral")
        u = MakeVectorVariable(4 * n, "signal")  # [q; v; q_d; v_d]
        errors = [symbolic_abs(u[i] - u[2 * n + i]) for i in range(2 * n)]
        elapsed = t - self._start_time
        integrands = SymbolicVectorSystem(
            time=t,
            state=x,
            input=u,
            dynamics=errors + [elapsed * e for e in errors],
            output=x,
        )
        builder = DiagramBuilder()
        signals = builder.AddNamedSystem("signals", Multiplexer([n] * 4))
        integrals = builder.AddNamedSystem("integrands", integrands)
        builder.Connect(signals.get_output_port(), integrals.get_input_port())
        self._inputs = {
            name: builder.ExportInput(signals.get_input_port(i), name)
            for i, name in enumerate(("q", "v", "q_d", "v_d"))
        }
        builder.ExportOutput(integrals.get_output_port(), "integrals")
        builder.BuildInto(self)
        self.set_name("tracking_metrics")

    def get_q_input_port(self) -> InputPort:
        return self.GetInputPort("q")

    def get_v_input_port(self) -> InputPort:
        return self.GetInputPort("v")

    def get_q_d_input_port(self) -> InputPort:
        return self.GetInputPort("q_d")

    def get_v_d_input_port(self) -> InputPort:
        return self.GetInputPort("v_d")

    def get_integrals_output_port(self) -> OutputPort:
        return self.GetOutputPort("integrals")

    def GetIntegrals(self, context: Context) -> dict[str, np.ndarray]:
        """{"iae_q", "iae_v", "itae_q", "itae_v"}: each (n,), at `context`'s time
        (a context of this diagram)."""
        x = context.get_continuous_state_vector().CopyToVector().reshape(4, self._n)
        return dict(zip(("iae_q", "iae_v", "itae_q", "itae_v"), x, strict=True))


def _Hermite(t0, t1, x0, x1, dx0, dx1, t):
    """The cubic Hermite interpolant of (x, dx/dt) given at t0 and t1."""
    h = t1 - t0
    s = (t - t0) / h
    h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
    h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
    return h00 * x0 + h10 * h * dx0 + h01 * x1 + h11 * h * dx1


def CalcSettlingTime(t, q_e, v_e, threshold: float) -> float | None:
    """The first time after which max_i |q_e,i| stays below `threshold`, from
    samples t (N,), q_e (N, n) and its derivative v_e (N, n): for each coordinate
    the last crossing is located on the cubic Hermite interpolant between the
    samples around it (by bisection). None if an error is above the threshold
    at the last sample; t[0] if it never is."""
    t = np.asarray(t, float)
    q_e, v_e = (np.asarray(x, float).reshape(len(t), -1) for x in (q_e, v_e))
    settled = float(t[0])
    for i in range(q_e.shape[1]):
        above = np.flatnonzero(np.abs(q_e[:, i]) > threshold)
        if len(above) == 0:
            continue
        k = above[-1]
        if k == len(t) - 1:
            return None
        args = (t[k], t[k + 1], q_e[k, i], q_e[k + 1, i], v_e[k, i], v_e[k + 1, i])
        low, high = t[k], t[k + 1]
        for _ in range(60):  # halves the bracket to far below the sample spacing
            middle = 0.5 * (low + high)
            if abs(_Hermite(*args, middle)) > threshold:
                low = middle
            else:
                high = middle
        settled = max(settled, high)
    return settled
