"""One meaning of "finite number > 0" for every configuration that asks for one:
a real number (numpy's included), not a bool, finite and > 0."""

import math

import numpy as np
import pytest

from systems.arguments import (
    IsFiniteNumber,
    IsFinitePositive,
    IsNumber,
    RequireFinitePositive,
)
from systems.event_driven.integration import (
    EventDrivenIntegration,
    RequireSupportedAccuracy,
)
from systems.fixed_time_laws import (
    FixedTimeObserverParameters,
    FixedTimePDParameters,
    SlidingModeParameters,
)

REFUSED = [True, False, np.bool_(True), math.nan, math.inf, -math.inf, 0.0, -1.0, "1"]
ACCEPTED = [1, 0.5, np.float64(2.0), np.float32(0.25), np.int64(3)]


@pytest.mark.parametrize("value", REFUSED)
def test_finite_positive_refuses(value):
    assert not IsFinitePositive(value)
    with pytest.raises(ValueError, match=r"x=.* must be a finite number > 0"):
        RequireFinitePositive("x", value)


@pytest.mark.parametrize("value", ACCEPTED)
def test_finite_positive_accepts(value):
    assert IsFinitePositive(value) and IsFiniteNumber(value) and IsNumber(value)
    assert RequireFinitePositive("x", value) is value


def test_numbers_exclude_bools():
    assert not IsNumber(True) and not IsNumber(np.bool_(False))
    assert IsFiniteNumber(0.0) and IsFiniteNumber(-2) and not IsFiniteNumber(math.nan)


@pytest.mark.parametrize(
    "make, name",
    [
        (lambda v: EventDrivenIntegration(entry_tolerance=v), "entry_tolerance"),
        (lambda v: EventDrivenIntegration(rate_time_step=v), "rate_time_step"),
        (lambda v: FixedTimeObserverParameters(mu1=v), "mu1"),
        (lambda v: FixedTimePDParameters(k1=v), "k1"),
        (lambda v: SlidingModeParameters(eta=v), "eta"),
    ],
)
@pytest.mark.parametrize("value", [True, math.nan, 0.0])
def test_configurations_share_one_meaning(make, name, value):
    """EventDrivenIntegration(entry_tolerance=True) was accepted while
    FixedTimeObserverParameters(mu1=True) was refused: both are refused now."""
    with pytest.raises(ValueError, match=rf"{name}=.* must be a finite number > 0"):
        make(value)
    make(np.float64(0.5))


@pytest.mark.parametrize("value", [True, math.nan, math.inf, 0.0, "1e-6"])
def test_supported_accuracy_is_a_finite_number(value):
    with pytest.raises(ValueError, match=r"must be a finite number > 0"):
        RequireSupportedAccuracy(value)
    assert RequireSupportedAccuracy(np.float64(1e-6)) == 1e-6
