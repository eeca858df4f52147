"""The distributions of the Monte Carlo study's inputs: one sampled input
(Distribution) and its YAML form (ParseDistribution)."""

import dataclasses
import math

import numpy as np

__all__ = [
    "ConfigError",
    "Distribution",
    "IsNumber",
    "NormalQuantile",
    "ParseDistribution",
]


class ConfigError(ValueError):
    """A distributions file that cannot be used; the message names the key."""


@dataclasses.dataclass(frozen=True)
class Distribution:
    """One sampled input: kind "constant" (parameters [value]), "uniform" /
    "log_uniform" ([low, high], log_uniform needs 0 < low), "normal" ([mean,
    std], std >= 0) or "choice" (the values, with optional `weights` >= 0)."""

    kind: str
    parameters: tuple
    weights: tuple | None = None
    #: Where it was given (for error messages).
    where: str = "distribution"

    def __post_init__(self):
        kinds = ("constant", "uniform", "log_uniform", "normal", "choice")
        if self.kind not in kinds:
            raise ConfigError(f"{self.where}: kind {self.kind!r} is not one of {kinds}")
        if self.kind == "choice":
            self._CheckChoice()
            return
        if self.weights is not None:
            raise ConfigError(f"{self.where}: weights only go with choice")
        p = self.parameters
        expected = 1 if self.kind == "constant" else 2
        if len(p) != expected or not all(IsNumber(x) for x in p):
            raise ConfigError(
                f"{self.where}: {self.kind} takes {expected} finite number(s), got "
                f"{list(p)!r}"
            )
        if self.kind in ("uniform", "log_uniform") and not p[0] < p[1]:
            raise ConfigError(
                f"{self.where}: {self.kind} [{p[0]!r}, {p[1]!r}] needs low < high"
            )
        if self.kind == "log_uniform" and not p[0] > 0:
            raise ConfigError(
                f"{self.where}: log_uniform [{p[0]!r}, {p[1]!r}] needs 0 < low"
            )
        if self.kind == "normal" and p[1] < 0:
            raise ConfigError(f"{self.where}: normal std {p[1]!r} must be >= 0")

    def _CheckChoice(self) -> None:
        p = self.parameters
        if not p:
            raise ConfigError(f"{self.where}: choice needs at least one value")
        if self.weights is not None:
            w = self.weights
            if len(w) != len(p) or not all(IsNumber(x) and x >= 0 for x in w):
                raise ConfigError(
                    f"{self.where}: weights {list(w)!r} must be {len(p)} numbers "
                    ">= 0, one per value"
                )
            if sum(w) <= 0:
                raise ConfigError(f"{self.where}: weights {list(w)!r} sum to 0")

    def Sample(self, rng: np.random.Generator):
        """One draw; always exactly one call to `rng` (constants too), so that
        the draws after it do not depend on this input's kind."""
        u = rng.random()
        p = self.parameters
        if self.kind == "constant":
            return p[0]
        if self.kind == "uniform":
            return float(p[0] + (p[1] - p[0]) * u)
        if self.kind == "log_uniform":
            return float(
                math.exp(math.log(p[0]) + (math.log(p[1]) - math.log(p[0])) * u)
            )
        if self.kind == "normal":
            # The inverse CDF of one uniform draw (no scipy): Acklam's rational
            # approximation refined by one Halley step, exact to ~1e-15.
            return float(p[0] + p[1] * NormalQuantile(u))
        weights = np.ones(len(p)) if self.weights is None else np.asarray(self.weights)
        cumulative = np.cumsum(weights) / weights.sum()
        k = min(int(np.searchsorted(cumulative, u, side="right")), len(p) - 1)
        return p[k]

    def Bounds(self) -> tuple[float, float] | None:
        """The support's (low, high) for numeric kinds; None for normal."""
        p = self.parameters
        if self.kind == "constant":
            return (p[0], p[0])
        if self.kind in ("uniform", "log_uniform"):
            return (p[0], p[1])
        if self.kind == "choice" and all(IsNumber(x) for x in p):
            return (min(p), max(p))
        return None


def IsNumber(value) -> bool:
    """Whether `value` is a finite int or float (not a bool)."""
    return (
        isinstance(value, int | float)
        and not isinstance(value, bool)
        and math.isfinite(value)
    )


def NormalQuantile(u: float) -> float:
    """The standard normal distribution's inverse CDF at `u` (-inf at 0, inf at
    1): Acklam's rational approximation refined by one Halley step."""
    if u <= 0.0:
        return -math.inf
    if u >= 1.0:
        return math.inf
    a = (-39.69683028665376, 220.9460984245205, -275.9285104469687,
         138.3577518672690, -30.66479806614716, 2.506628277459239)  # fmt: skip
    b = (-54.47609879822406, 161.5858368580409, -155.6989798598866,
         66.80131188771972, -13.28068155288572)  # fmt: skip
    c = (-0.007784894002430293, -0.3223964580411365, -2.400758277161838,
         -2.549732539343734, 4.374664141464968, 2.938163982698783)  # fmt: skip
    d = (0.007784695709041462, 0.3224671290700398, 2.445134137142996,
         3.754408661907416)  # fmt: skip
    if u < 0.02425 or u > 1 - 0.02425:
        s = math.sqrt(-2 * math.log(min(u, 1 - u)))
        x = (((((c[0] * s + c[1]) * s + c[2]) * s + c[3]) * s + c[4]) * s + c[5]) / (
            (((d[0] * s + d[1]) * s + d[2]) * s + d[3]) * s + 1
        )
        x = x if u < 0.5 else -x
    else:
        s = u - 0.5
        r = s * s
        x = (((((a[0] * r + a[1]) * r + a[2]) * r + a[3]) * r + a[4]) * r + a[5]) * s
        x /= ((((b[0] * r + b[1]) * r + b[2]) * r + b[3]) * r + b[4]) * r + 1
    # One Halley step on Phi(x) - u.
    e = 0.5 * math.erfc(-x / math.sqrt(2)) - u
    step = e * math.sqrt(2 * math.pi) * math.exp(x * x / 2)
    return x - step / (1 + x * step / 2)


def ParseDistribution(where: str, value) -> Distribution:
    """A Distribution from its YAML form (a number, or a one-key mapping
    uniform / log_uniform / normal / choice, choice with optional weights)."""
    if IsNumber(value) or isinstance(value, str | bool):
        return Distribution("constant", (value,), where=where)
    if not isinstance(value, dict):
        raise ConfigError(
            f"{where}: {value!r} is not a distribution (a number or one of "
            "{uniform: [low, high]}, {log_uniform: [low, high]}, {normal: [mean, "
            "std]}, {choice: [values], weights: [w]})"
        )
    kinds = [key for key in value if key != "weights"]
    if len(kinds) != 1:
        raise ConfigError(
            f"{where}: {value!r} must have exactly one of the keys uniform, "
            "log_uniform, normal, choice (and weights only with choice)"
        )
    kind = kinds[0]
    parameters = value[kind]
    if not isinstance(parameters, list):
        raise ConfigError(f"{where}.{kind}: {parameters!r} is not a list")
    weights = value.get("weights")
    if weights is not None and not isinstance(weights, list):
        raise ConfigError(f"{where}.weights: {weights!r} is not a list")
    return Distribution(
        kind,
        tuple(parameters),
        None if weights is None else tuple(weights),
        where=where,
    )
