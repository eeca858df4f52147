"""A non-ideal sensor: what the controller measures of the plant's reduced
q, v, sampled at the controller's sampling instants t_j = j T.

Per signal x (q or v), in this order:

1. delay of k whole sampling periods: a discrete FIFO updated at the sampling
   instants; at t_j the measurement is x(t_j-k) (x(t_0) until k samples have
   been taken);
2. Gaussian noise: + std_i z_j,i, z_j standard normal: row j mod B of a block
   of B = NOISE_BLOCK samples drawn at once from
   `np.random.default_rng([seed, j // B, j < 0])` (q's from its first n
   numbers, v's from the next n), so the noise at sample j is a pure function
   of the seed and of j: a run is reproducible from its scenario alone,
   whatever else runs (one generator per block rather than per sample: making
   a generator costs about 25 us, a tenth of a 1 kHz sample's work);
3. quantization: rounded to the nearest multiple of the quantum.

Between the instants the noise is held (the index is that of the last instant);
the controller reads the measurement only at the instants.
"""

import dataclasses
import math

import numpy as np
from pydrake.systems.framework import Context, InputPort, LeafSystem, OutputPort

from systems.arguments import (
    IsFiniteNumber,
    RequireNumberList,
    RequireSampledModelArguments,
)
from systems.last_value import LastValue
from systems.ports import DeclareSampledState

__all__ = [
    "DelaySamples",
    "SensorParameters",
    "NOISE_BLOCK",
    "SensorNoiseBlock",
    "NoiseBlockAndRow",
    "SensorNoise",
    "SensorModel",
]

# Sampling instants are computed by Drake as offset + k period; the index of
# an instant is found despite the rounding.
_INDEX_TOLERANCE = 1e-6


def DelaySamples(delay: float, period: float) -> int:
    """`delay` as a whole number k >= 0 of sampling periods; a ValueError naming
    both values otherwise."""
    if not (IsFiniteNumber(delay) and delay >= 0.0):
        raise ValueError(
            f"delay={delay!r} must be a finite number of seconds >= 0 (0: none)"
        )
    k = round(delay / period)
    if not math.isclose(k * period, delay, rel_tol=1e-9, abs_tol=1e-12 * period):
        raise ValueError(
            f"delay={delay!r} s is not a whole number of sampling periods "
            f"(sampling_period={period!r} s); the sensor delays by whole samples"
        )
    return int(k)


@dataclasses.dataclass
class SensorParameters:
    """Noise, quantization and delay of the measured reduced q, v; each list is
    empty (none) or has one entry per reduced coordinate."""

    # Per coordinate std of Gaussian noise on the measured q (rad), finite
    # numbers >= 0; empty (the default): none.
    q_noise_std: list[float] = dataclasses.field(default_factory=list)
    # Per coordinate std on the measured v (rad/s); empty (the default): none.
    v_noise_std: list[float] = dataclasses.field(default_factory=list)
    # Per coordinate quantum of the measured q (rad), finite numbers > 0;
    # empty (the default): none.
    q_quantization: list[float] = dataclasses.field(default_factory=list)
    # Per coordinate quantum of the measured v (rad/s); empty (the default):
    # none.
    v_quantization: list[float] = dataclasses.field(default_factory=list)
    # Measurement delay (s), a whole number of sampling periods (checked
    # against the SampledRobust controller's sampling_period); 0 (the default): none.
    delay: float = 0.0
    # Seed of the noise, an integer >= 0. Default 0.
    seed: int = 0

    def __post_init__(self):
        for name in ("q_noise_std", "v_noise_std"):
            RequireNumberList(
                f"SensorParameters.{name}", getattr(self, name),
                check=lambda x: x >= 0.0,
                what="finite numbers >= 0 (empty: no noise)",
            )  # fmt: skip
        for name in ("q_quantization", "v_quantization"):
            RequireNumberList(
                f"SensorParameters.{name}", getattr(self, name),
                check=lambda x: x > 0.0,
                what="finite numbers > 0 (empty: no quantization)",
            )  # fmt: skip
        if not (IsFiniteNumber(self.delay) and self.delay >= 0.0):
            raise ValueError(
                f"SensorParameters.delay={self.delay!r} must be a finite number of "
                "seconds >= 0 (0: none)"
            )
        seed = self.seed
        if not (isinstance(seed, int | np.integer) and not isinstance(seed, bool)):
            raise ValueError(f"SensorParameters.seed={seed!r} must be an integer >= 0")
        if seed < 0:
            raise ValueError(f"SensorParameters.seed={seed!r} must be an integer >= 0")

    def HasNoise(self) -> bool:
        return bool(self.q_noise_std or self.v_noise_std)

    def IsSet(self) -> bool:
        return bool(
            self.HasNoise()
            or self.q_quantization
            or self.v_quantization
            or self.delay != 0.0
        )


#: Samples of noise drawn per generator (one second at 1 kHz).
NOISE_BLOCK = 1000


def SensorNoiseBlock(seed: int, block: int, negative: bool, size: int) -> np.ndarray:
    """The (NOISE_BLOCK, 2 size) standard normal numbers of block `block` of
    the sample indices of one sign: row r belongs to index
    +-(block NOISE_BLOCK + r)."""
    entropy = [int(seed), int(block), int(negative)]
    return np.random.default_rng(entropy).standard_normal((NOISE_BLOCK, 2 * size))


def NoiseBlockAndRow(index: int) -> tuple[tuple[int, bool], int]:
    """((block, negative), row): where sample `index`'s noise lies among the
    SensorNoiseBlock draws."""
    block, row = divmod(abs(int(index)), NOISE_BLOCK)
    return (block, index < 0), row


def SensorNoise(seed: int, index: int, size: int) -> np.ndarray:
    """The standard normal numbers z_j (2 size: q's, then v's) of sample
    `index`, a pure function of (seed, index)."""
    key, row = NoiseBlockAndRow(index)
    return SensorNoiseBlock(seed, *key, size)[row]


class SensorModel(LeafSystem):
    """The sensor chain of the module docstring on the true reduced q, v:
    outputs the measured q, v the controller reads. With a delay of k samples
    the discrete state is a FIFO of the last k samples [q; v] (newest first)
    and a flag (filled); without delay the system has no state.

    .. pydrake_system::

        name: SensorModel
        input_ports:
        - q
        - v
        output_ports:
        - q_measured
        - v_measured
    """

    def __init__(self, *, size: int, period: float, parameters: SensorParameters):
        super().__init__()
        p = self._parameters = dataclasses.replace(parameters)
        self._period = RequireSampledModelArguments(
            size=size, period=period,
            q_noise_std=p.q_noise_std, v_noise_std=p.v_noise_std,
            q_quantization=p.q_quantization, v_quantization=p.v_quantization,
        )  # fmt: skip
        n = self._n = size
        self.set_name("sensor_model")
        self._delay = DelaySamples(p.delay, self._period)
        zeros = [0.0] * n
        self._std = np.asarray((p.q_noise_std or zeros) + (p.v_noise_std or zeros))
        self._has_noise = p.HasNoise()
        self._quanta = [
            np.asarray(q, float) if q else None
            for q in (p.q_quantization, p.v_quantization)
        ]
        self._noise = LastValue()
        self._q = self.DeclareVectorInputPort("q", n)
        self._v = self.DeclareVectorInputPort("v", n)
        self._fifo = None
        if self._delay > 0:
            self._fifo = DeclareSampledState(
                self, size=2 * n * self._delay + 1, period=self._period,
                initial=self._Filled, update=self._Shifted,
            )  # fmt: skip
        self._outputs = {
            name: self.DeclareVectorOutputPort(
                name, n, lambda context, out, k=k: out.SetFromVector(
                    self._Measured(context)[k * n : (k + 1) * n]
                ),
            )
            for k, name in enumerate(("q_measured", "v_measured"))
        }  # fmt: skip

    def period(self) -> float:
        return self._period

    def delay_samples(self) -> int:
        return self._delay

    def get_q_input_port(self) -> InputPort:
        return self._q

    def get_v_input_port(self) -> InputPort:
        return self._v

    def get_q_measured_output_port(self) -> OutputPort:
        return self._outputs["q_measured"]

    def get_v_measured_output_port(self) -> OutputPort:
        return self._outputs["v_measured"]

    def SampleIndex(self, time: float) -> int:
        """The index j of the last sampling instant t_j = j T at or before `time`."""
        return math.floor(time / self._period + _INDEX_TOLERANCE)

    def _Current(self, context: Context) -> np.ndarray:
        return np.concatenate([self._q.Eval(context), self._v.Eval(context)])

    def _Delayed(self, context: Context) -> np.ndarray:
        if self._fifo is None:
            return self._Current(context)
        values = context.get_discrete_state(self._fifo).value()
        if values[-1] == 0.0:  # before the FIFO is filled at initialization
            return self._Current(context)
        return values[-1 - 2 * self._n : -1]  # the oldest sample

    def _Measured(self, context: Context) -> np.ndarray:
        x = np.array(self._Delayed(context), float)  # a copy, never the state
        if self._has_noise:
            j = self.SampleIndex(context.get_time())
            key, row = NoiseBlockAndRow(j)
            z = self._noise.Get(
                key,
                lambda: SensorNoiseBlock(self._parameters.seed, *key, self._n),
            )[row]
            x += self._std * z
        n = self._n
        for k, quantum in enumerate(self._quanta):
            if quantum is not None:
                block = slice(k * n, (k + 1) * n)
                x[block] = quantum * np.round(x[block] / quantum)
        return x

    def _Filled(self, context: Context) -> np.ndarray:
        return np.concatenate([np.tile(self._Current(context), self._delay), [1.0]])

    def _Shifted(self, context: Context, values: np.ndarray) -> np.ndarray:
        m = 2 * self._n
        return np.concatenate([self._Current(context), values[: -1 - m], [1.0]])
