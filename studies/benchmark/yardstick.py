"""The benchmark's yardstick: a fixed workload timed in the same process as the
project's runs, so that a run's wall time divided by the yardstick's (a time in
"yardsticks") means the same on a busier or a faster machine.

The workload is STEPS fixed RK4 steps of STEP seconds (30 s) of the raw closed
loop of the paper's case 1 on the planar benchmark: the closed-form reduced
model of `models/planar_reference.py` (actual parameters for the plant, nominal
for the controller), the robust controller (30) = the PD-like law (17) + the
observer (27) with sgn evaluated directly, and the paper's disturbance, with
IAE/ITAE integrated as extra states. It is written in C
(studies/benchmark/yardstick.c), compiled on first use with the system's C
compiler (`cc -O2 -shared -fPIC`) into a cache folder under the system's
temporary directory (never into the source tree), and called through ctypes.

Without a C compiler the yardstick is the same closed loop in pure Python
(no NumPy) for PYTHON_STEPS steps, labelled as such: its unit is then a
different one, and figures in yardsticks compare only with figures measured
with the same kind.
"""

import ctypes
import dataclasses
import hashlib
import math
import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

from models.parameters import (
    ACTUAL_PARAMETERS,
    NOMINAL_PARAMETERS,
    PlanarFreeFlyerParameters,
)

__all__ = [
    "SOURCE",
    "STEP",
    "STEPS",
    "PYTHON_STEPS",
    "COMPILE",
    "NSTATES",
    "Compile",
    "CompiledLoop",
    "PythonLoop",
    "Loop",
    "Measure",
]

SOURCE = Path(__file__).with_name("yardstick.c")
#: The compiled workload: STEPS RK4 steps of STEP s.
STEP = 1e-4
STEPS = 300_000
#: The pure-Python fallback's fixed size (STEP s each).
PYTHON_STEPS = 3_000
#: The compiler command (the library path follows -o).
COMPILE = ("cc", "-O2", "-shared", "-fPIC")
NSTATES = 24
_double_p = ctypes.POINTER(ctypes.c_double)


def _Parameters(parameters: PlanarFreeFlyerParameters) -> list[float]:
    return [getattr(parameters, f.name) for f in dataclasses.fields(parameters)]


def _Inputs() -> dict:
    """The fixed workload's inputs: the defaults (the paper's Section 4) and
    case 1's initial state, read from the project's own definitions."""
    from diagrams.scenario import PAPER_CASES, Scenario

    scenario = Scenario()
    pd, observer, disturbance = (
        scenario.fixed_time_pd,
        scenario.observer,
        scenario.disturbance,
    )
    q0, v0 = PAPER_CASES["case1"]
    return {
        "nominal": _Parameters(NOMINAL_PARAMETERS),
        "actual": _Parameters(ACTUAL_PARAMETERS),
        "gains": [pd.k1, pd.k2, pd.h1, pd.h2, *pd.Exponents()]
        + [observer.mu1, observer.mu2, observer.gamma],
        "disturbance": [
            float(x) * disturbance.enabled
            for x in (
                *disturbance.amplitude,
                *disturbance.frequency,
                *disturbance.offset,
            )
        ],
        "q_d": [0.0, 0.0, 0.0],
        # [q, v, vhat = v, deltahat = 0, 12 metric integrals]
        "x0": [*q0, *v0, *v0] + [0.0] * 15,
    }


def _CacheFolder() -> Path:
    return Path(tempfile.gettempdir()) / f"fixed-time-yardstick-{os.getuid()}"


def Compile() -> Path | None:
    """The shared library of SOURCE (compiled unless cached for this source and
    command), or None if there is no C compiler."""
    if shutil.which(COMPILE[0]) is None:
        return None
    text = SOURCE.read_bytes()
    key = hashlib.sha256(text + " ".join(COMPILE).encode()).hexdigest()[:16]
    folder = _CacheFolder()
    library = folder / f"yardstick-{key}.so"
    if not library.exists():
        folder.mkdir(parents=True, exist_ok=True)
        partial = folder / f"yardstick-{key}.{os.getpid()}.so"
        subprocess.run(
            [*COMPILE, "-o", str(partial), str(SOURCE), "-lm"],
            check=True,
            capture_output=True,
        )
        os.replace(partial, library)
    return library


class CompiledLoop:
    """The compiled closed loop and model (ctypes)."""

    def __init__(self, library: Path):
        self.library = library
        self._dll = ctypes.CDLL(str(library))
        self._dll.yardstick_integrate.restype = ctypes.c_long
        self._dll.yardstick_integrate.argtypes = [_double_p] * 5 + [
            ctypes.c_double,
            ctypes.c_long,
            _double_p,
        ]
        self._dll.yardstick_mass_and_bias.restype = None
        self._dll.yardstick_mass_and_bias.argtypes = [_double_p] * 5

    @staticmethod
    def _Array(values):
        return (ctypes.c_double * len(values))(*values)

    def MassMatrixAndBias(self, parameters: PlanarFreeFlyerParameters, q, v):
        """(M*(q) as 3 rows, C*(q, v) v) of the C model."""
        M, bias = (ctypes.c_double * 9)(), (ctypes.c_double * 3)()
        self._dll.yardstick_mass_and_bias(
            self._Array(_Parameters(parameters)),
            self._Array([float(x) for x in q]),
            self._Array([float(x) for x in v]),
            M,
            bias,
        )
        return [list(M[3 * k : 3 * k + 3]) for k in range(3)], list(bias)

    def Integrate(self, inputs: dict, steps: int, h: float) -> list[float]:
        x = self._Array(inputs["x0"])
        self._dll.yardstick_integrate(
            *(self._Array(inputs[key]) for key in ("nominal", "actual", "gains")),
            self._Array(inputs["disturbance"]),
            self._Array(inputs["q_d"]),
            h,
            steps,
            x,
        )
        return list(x)


class PythonLoop:
    """The same closed loop and model in pure Python (the fallback)."""

    _W = ((1, 0, 0), (1, 1, 0), (1, 1, 1), (1, 1, 1))

    @staticmethod
    def _Model(p):
        m0, m1, m2, mt, i0, i1, i2, it, b0, a1, b1, a2, b2, a3, qt = p
        mass = (m0, m1, m2, mt)
        own = [
            [0.0] * 4,
            [b0, a1, 0.0, 0.0],
            [b0, a1 + b1, a2, 0.0],
            [b0, a1 + b1, a2 + b2, a3],
        ]
        total = sum(mass)
        com = [sum(mass[j] / total * own[j][a] for j in range(4)) for a in range(4)]
        c = [[own[i][a] - com[a] for a in range(4)] for i in range(4)]
        G = [
            [sum(mass[i] * c[i][a] * c[i][b] for i in range(4)) for b in range(4)]
            for a in range(4)
        ]
        return G, (i0, i1, i2, it), qt

    def _MassAndBias(self, model, q, v):
        G, inertia, qt = model
        W = self._W
        s2 = q[0] + q[1] + q[2]
        phi = (q[0], q[0] + q[1], s2, s2 + qt)
        r2 = v[0] + v[1] + v[2]
        rate = (v[0], v[0] + v[1], r2, r2)
        M = [[0.0] * 3 for _ in range(3)]
        bias = [0.0] * 3
        for a in range(4):
            f = 0.0
            for b in range(4):
                d = phi[a] - phi[b]
                g = G[a][b] * math.cos(d)
                for k in range(3):
                    for j in range(3):
                        M[k][j] += g * W[a][k] * W[b][j]
                f += G[a][b] * math.sin(d) * rate[b] * rate[b]
            for k in range(3):
                bias[k] += f * W[a][k]
                for j in range(3):
                    M[k][j] += inertia[a] * W[a][k] * W[a][j]
        return M, bias

    def MassMatrixAndBias(self, parameters: PlanarFreeFlyerParameters, q, v):
        model = self._Model(_Parameters(parameters))
        return self._MassAndBias(model, [float(x) for x in q], [float(x) for x in v])

    @staticmethod
    def _Solve3(A, b):
        L00 = math.sqrt(A[0][0])
        L10, L20 = A[1][0] / L00, A[2][0] / L00
        L11 = math.sqrt(A[1][1] - L10 * L10)
        L21 = (A[2][1] - L20 * L10) / L11
        L22 = math.sqrt(A[2][2] - L20 * L20 - L21 * L21)
        y0 = b[0] / L00
        y1 = (b[1] - L10 * y0) / L11
        y2 = (b[2] - L20 * y0 - L21 * y1) / L22
        x2 = y2 / L22
        x1 = (y1 - L21 * x2) / L11
        return [(y0 - L10 * x1 - L20 * x2) / L00, x1, x2]

    def Integrate(self, inputs: dict, steps: int, h: float) -> list[float]:
        nominal, actual = self._Model(inputs["nominal"]), self._Model(inputs["actual"])
        k1, k2, h1, h2, a1, a2, b1, b2, mu1, mu2, g = inputs["gains"]
        dist, q_d = inputs["disturbance"], inputs["q_d"]

        def sig(x, a):
            return math.copysign(abs(x) ** a, x)

        def rates(t, x):
            q, v, vhat, dhat = x[0:3], x[3:6], x[6:9], x[9:12]
            Mn, Cn = self._MassAndBias(nominal, q, v)
            Ma, Ca = self._MassAndBias(actual, q, v)
            q_e = [q[i] - q_d[i] for i in range(3)]
            u = [
                -(k1 * sig(q_e[i], a1) + k2 * sig(v[i], a2))
                - (h1 * sig(q_e[i], b1) + h2 * sig(v[i], b2))
                for i in range(3)
            ]
            tau_c = [
                Cn[k] + sum(Mn[k][j] * (u[j] - dhat[j]) for j in range(3))
                for k in range(3)
            ]
            vdot = self._Solve3(
                Ma,
                [
                    tau_c[k] + dist[k] * math.cos(dist[3 + k] * t) + dist[6 + k] - Ca[k]
                    for k in range(3)
                ],
            )
            drift = self._Solve3(Mn, [tau_c[k] - Cn[k] for k in range(3)])
            out = [0.0] * NSTATES
            for i in range(3):
                e = vhat[i] - v[i]
                sgn = (e > 0) - (e < 0)
                out[i], out[3 + i] = v[i], vdot[i]
                out[6 + i] = drift[i] + dhat[i] - mu1 * (sig(e, 0.5) + g * sig(e, 1.5))
                out[9 + i] = -mu2 * (0.5 * sgn + 2 * g * e + 1.5 * g * g * sig(e, 2.0))
                out[12 + i], out[15 + i] = abs(q_e[i]), abs(v[i])
                out[18 + i], out[21 + i] = t * abs(q_e[i]), t * abs(v[i])
            return out

        x = list(inputs["x0"])
        for s in range(steps):
            t = s * h
            r1 = rates(t, x)
            r2 = rates(t + 0.5 * h, [x[j] + 0.5 * h * r1[j] for j in range(NSTATES)])
            r3 = rates(t + 0.5 * h, [x[j] + 0.5 * h * r2[j] for j in range(NSTATES)])
            r4 = rates(t + h, [x[j] + h * r3[j] for j in range(NSTATES)])
            x = [
                x[j] + h / 6.0 * (r1[j] + 2 * r2[j] + 2 * r3[j] + r4[j])
                for j in range(NSTATES)
            ]
        return x


def Loop(kind: str = "auto"):
    """("c", CompiledLoop) or ("python", PythonLoop): kind "auto" takes the
    compiled loop if a C compiler is available."""
    if kind not in ("auto", "c", "python"):
        raise ValueError(f"kind={kind!r} is not 'auto', 'c' or 'python'")
    if kind != "python":
        library = Compile()
        if library is not None:
            return "c", CompiledLoop(library)
        if kind == "c":
            raise RuntimeError(f"no C compiler ({COMPILE[0]}) for the yardstick")
    return "python", PythonLoop()


def _Metrics(x: list[float]) -> dict:
    return {
        "iae_q": x[12:15],
        "iae_v": x[15:18],
        "itae_q": x[18:21],
        "itae_v": x[21:24],
    }


def Measure(*, steps: int | None = None, repeats: int = 3, kind="auto") -> dict:
    """Times the yardstick (the minimum of `repeats` runs) and returns its wall
    time, the final state's metrics and what it ran: STEPS steps (PYTHON_STEPS
    for the pure-Python fallback) unless `steps` is given (tests)."""
    kind, loop = Loop(kind)
    if steps is None:
        steps = STEPS if kind == "c" else PYTHON_STEPS
    inputs = _Inputs()
    walls, final = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        final = loop.Integrate(inputs, steps, STEP)
        walls.append(time.perf_counter() - start)
    if not all(map(math.isfinite, final)):
        raise AssertionError("the yardstick's closed loop diverged")
    return {
        "kind": kind,
        "label": (
            f"compiled C ({' '.join(COMPILE)}), {steps:,} RK4 steps of {STEP:g} s"
            if kind == "c"
            else f"pure Python (no C compiler), {steps:,} RK4 steps of {STEP:g} s"
        ),
        "steps": steps,
        "step": STEP,
        "horizon": steps * STEP,
        "derivative_evaluations": 4 * steps,
        "repeats": repeats,
        "wall_seconds": min(walls),
        "all_wall_seconds": walls,
        "metrics": _Metrics(final),
        "final_q": final[0:3],
    }
