"""Tracking-error metrics as accurate as the trajectory itself: the paper's IAE
and ITAE (Tables II, III) integrated as continuous states with the simulation,
and settling times located on the cubic Hermite interpolant of the logged
(q_e, v_e = q_e') between integrator steps.

(Witness functions could locate threshold crossings during the simulation, but a
steady-state error that oscillates around a threshold then costs an isolated
event, tens of steps, per crossing.)"""

import numpy as np
from pydrake.systems.framework import (
    Context,
    ContinuousState,
    InputPort,
    LeafSystem,
    OutputPort,
)

from systems.arguments import IsFiniteNumber


class TrackingMetrics(LeafSystem):
    """Integrates, from the start time t0, per coordinate i:

        IAE_q,i  = int |q_e,i| dt,      IAE_v,i  = int |v_e,i| dt,
        ITAE_q,i = int t |q_e,i| dt,    ITAE_v,i = int t |v_e,i| dt,

    (t measured from t0), with q_e = q - q_d, v_e = v - v_d; the continuous state is
    [IAE_q; IAE_v; ITAE_q; ITAE_v] (4n).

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
        if not (isinstance(size, int) and size > 0):
            raise ValueError(f"size={size!r} must be a positive integer")
        if not IsFiniteNumber(start_time):
            raise ValueError(f"start_time={start_time!r} must be a finite number")
        self.set_name("tracking_metrics")
        self._n = size
        self._start_time = float(start_time)
        self._q = self.DeclareVectorInputPort("q", size)
        self._v = self.DeclareVectorInputPort("v", size)
        self._q_d = self.DeclareVectorInputPort("q_d", size)
        self._v_d = self.DeclareVectorInputPort("v_d", size)
        self.DeclareContinuousState(4 * size)
        self._rates = np.zeros(4 * size)
        n = size
        self._slots = (
            self._rates[:n],
            self._rates[n : 2 * n],
            self._rates[: 2 * n],
            self._rates[2 * n :],
        )
        self._integrals = self.DeclareVectorOutputPort(
            "integrals",
            4 * size,
            lambda context, out: out.SetFromVector(
                context.get_continuous_state_vector().CopyToVector()
            ),
            prerequisites_of_calc={self.xc_ticket()},
        )

    def get_q_input_port(self) -> InputPort:
        return self._q

    def get_v_input_port(self) -> InputPort:
        return self._v

    def get_q_d_input_port(self) -> InputPort:
        return self._q_d

    def get_v_d_input_port(self) -> InputPort:
        return self._v_d

    def get_integrals_output_port(self) -> OutputPort:
        return self._integrals

    def DoCalcTimeDerivatives(
        self, context: Context, derivatives: ContinuousState
    ) -> None:
        # [|q_e|; |v_e|; t |q_e|; t |v_e|] in a preallocated buffer (these
        # derivatives are evaluated at every stage of every step).
        q_slot, v_slot, errors, weighted = self._slots
        np.subtract(self._q.Eval(context), self._q_d.Eval(context), out=q_slot)
        np.subtract(self._v.Eval(context), self._v_d.Eval(context), out=v_slot)
        np.abs(errors, out=errors)
        np.multiply(context.get_time() - self._start_time, errors, out=weighted)
        derivatives.get_mutable_vector().SetFromVector(self._rates)

    def GetIntegrals(self, context: Context) -> dict[str, np.ndarray]:
        """{"iae_q", "iae_v", "itae_q", "itae_v"}: each (n,), at `context`'s time."""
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
