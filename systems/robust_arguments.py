"""The arguments every implementation of the robust controller (30) takes: the
nominal model and the parameters of the law (17) and of the observer (27)."""

from systems.arguments import ValidatedArgument
from systems.fixed_time_laws import FixedTimeObserverParameters, FixedTimePDParameters
from systems.reduced_model import ReducedModel, RequireReducedModel

__all__ = ["ValidatedRobustArguments"]


def ValidatedRobustArguments(
    nominal, pd_parameters, observer_parameters
) -> tuple[ReducedModel, FixedTimePDParameters, FixedTimeObserverParameters]:
    """(nominal, pd_parameters, observer_parameters) checked: `nominal` a
    `ReducedModel`, the parameters re-validated copies (`ValidatedArgument`) of
    their dataclasses; errors name the argument."""
    return (
        RequireReducedModel("nominal", nominal),
        ValidatedArgument("pd_parameters", pd_parameters, FixedTimePDParameters),
        ValidatedArgument(
            "observer_parameters", observer_parameters, FixedTimeObserverParameters
        ),
    )
