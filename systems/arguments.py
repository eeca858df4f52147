"""Argument checks shared by the systems, diagrams and their configurations.

One meaning of each check: a "number" is a real number (numpy's included), not a
bool; a "finite number > 0" is such a number that is also finite and positive.
The errors name the argument and the value that was given.
"""

import dataclasses
import math
import numbers

import numpy as np

__all__ = [
    "IsNumber",
    "IsFiniteNumber",
    "IsFinitePositive",
    "RequireFinitePositive",
    "RequireFiniteNonnegative",
    "RequireFraction",
    "RequireSamplingPeriod",
    "RequireSampledModelArguments",
    "RequirePositiveFields",
    "RequireNumberList",
    "RequirePerCoordinate",
    "RequireInstance",
    "ValidatedArgument",
    "Validated",
    "ObserverEstimateVector",
]


def IsNumber(value) -> bool:
    """A real number (numpy's included), not a bool."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_)


def IsFiniteNumber(value) -> bool:
    """A finite real number, not a bool."""
    return IsNumber(value) and math.isfinite(value)


def IsFinitePositive(value) -> bool:
    """A finite real number > 0, not a bool."""
    return IsFiniteNumber(value) and value > 0


def RequireFinitePositive(
    name: str, value, *, what: str = "a finite number > 0", hint: str = ""
):
    """Returns `value` if it is a finite number > 0 (`IsFinitePositive`); else
    raises a ValueError "{name}={value!r} must be {what}{hint}" (`what` may
    name a unit, e.g. "a finite number of seconds > 0")."""
    if not IsFinitePositive(value):
        raise ValueError(f"{name}={value!r} must be {what}{hint}")
    return value


def RequireFiniteNonnegative(name: str, value):
    """Returns `value` if it is a finite number >= 0; else raises a ValueError
    naming it."""
    if not (IsFiniteNumber(value) and value >= 0):
        raise ValueError(f"{name}={value!r} must be a finite number >= 0")
    return value


def RequireFraction(name: str, value):
    """Returns `value` if it is a number in (0, 1]; else raises a ValueError
    naming it."""
    if not (IsFiniteNumber(value) and 0 < value <= 1):
        raise ValueError(f"{name}={value!r} must be a number in (0, 1]")
    return value


def RequireSamplingPeriod(period) -> float:
    """`period` as a float if it is a finite number of seconds > 0 (the sampling
    period of a sampled-data system); else a ValueError naming the value."""
    return float(
        RequireFinitePositive("period", period, what="a finite number of seconds > 0")
    )


def RequireSampledModelArguments(*, size, period, **lists) -> float:
    """The checks every sampled per-coordinate model (the sensor, the actuator)
    makes of its arguments: `size` a positive integer, `period` a sampling
    period (`RequireSamplingPeriod`) and each keyword list empty or of `size`
    entries (`RequirePerCoordinate`). Returns the period as a float."""
    if not (isinstance(size, int) and not isinstance(size, bool) and size > 0):
        raise ValueError(f"size={size!r} must be a positive integer")
    period = RequireSamplingPeriod(period)
    RequirePerCoordinate(size, **lists)
    return period


def RequirePositiveFields(owner: str, **values) -> None:
    """`RequireFinitePositive` on each keyword, named "{owner}.{keyword}"."""
    for name, value in values.items():
        RequireFinitePositive(f"{owner}.{name}", value)


def RequireNumberList(name: str, values, *, what: str = "numbers", check=None):
    """Returns `values` if it is a list (or tuple) of finite numbers, each
    satisfying `check` (if given); else raises a ValueError
    "{name}={values!r} must be a list of {what}"."""
    if not (
        isinstance(values, list | tuple)
        and all(IsFiniteNumber(x) and (check is None or check(x)) for x in values)
    ):
        raise ValueError(f"{name}={values!r} must be a list of {what}")
    return values


def RequirePerCoordinate(n: int, **lists) -> None:
    """Each keyword's list is empty (the option is off) or has one entry per
    reduced coordinate (n); a ValueError names the list, its size and n."""
    for name, values in lists.items():
        if len(values) not in (0, n):
            raise ValueError(
                f"{name}={list(values)!r} has {len(values)} entries; expected "
                f"{n} (one per reduced coordinate) or none"
            )


def RequireInstance(name: str, value, kind: type, *, example: str = ""):
    """Returns `value` if it is a `kind`; else raises a TypeError naming the
    argument, the expected type and what was given."""
    if not isinstance(value, kind):
        hint = f" (e.g. {example})" if example else ""
        raise TypeError(
            f"{name} must be of type {kind.__name__}{hint}, got {type(value).__name__}"
        )
    return value


def ValidatedArgument(name: str, parameters, kind: type):
    """A re-validated copy (see `Validated`) of a parameters argument of `kind`."""
    return Validated(RequireInstance(name, parameters, kind))


def Validated(parameters):
    """A re-validated copy of a parameters dataclass (running __post_init__ again,
    e.g. after a YAML load filled the fields of a default instance)."""
    return dataclasses.replace(parameters)


def ObserverEstimateVector(n: int, *, vhat_e, deltahat) -> np.ndarray:
    """[vhat_e; deltahat] as one vector, each checked to have shape (n,) and
    finite entries (a NaN would propagate through every later step)."""
    vhat_e, deltahat = np.asarray(vhat_e, float), np.asarray(deltahat, float)
    for name, value in (("vhat_e", vhat_e), ("deltahat", deltahat)):
        if value.shape != (n,):
            raise ValueError(f"{name} has shape {value.shape}, expected ({n},)")
        if not np.isfinite(value).all():
            raise ValueError(
                f"{name}={value.tolist()} must be finite (an initial estimate)"
            )
    return np.concatenate([vhat_e, deltahat])
