"""The robust fixed-time integrated controller (30) of Yao (2022) as a Diagram of
the nominal fixed-time PD-like controller and the fixed-time disturbance
observer."""

from pydrake.systems.framework import Context, Diagram, DiagramBuilder

from systems.disturbance_observer import FixedTimeDisturbanceObserver
from systems.fixed_time_laws import FixedTimeObserverParameters, FixedTimePDParameters
from systems.reduced_model import ReducedModel
from systems.robust_arguments import ValidatedRobustArguments
from systems.tracking_controllers import FixedTimePDController

__all__ = ["RobustFixedTimeController"]


class RobustFixedTimeController(Diagram):
    """tau_c = tau(17) - M*(q) deltahat, deltahat from the observer (27) driven by
    tau_c itself (the torque actually applied).

    .. pydrake_system::

        name: RobustFixedTimeController
        input_ports: [q, v, q_d, v_d, a_d]
        output_ports: [tau_c, deltahat, vhat_e]

    Internally: a `FixedTimePDController` with a ``deltahat`` input whose output
    feeds the observer's ``tau`` input; the observer's state-only ``deltahat``
    output closes the loop without an algebraic loop.

    Cost warning: under Drake's default error-controlled integration this
    plain right-hand side chatters at the observer's sgn on its sliding set.
    Case 1 of the paper (`Scenario(controller=RobustContinuous())`, RK3 at accuracy
    1e-4) took 95,976 integrator steps (301,524 derivative evaluations, 155 s
    of CPU) for ONE simulated second; 10 s did not finish in 15 minutes. Use
    the exact event-driven loop (`EventDrivenRobustLoop`, the same solution:
    204 steps, 0.9 s for that second) or the sampled-data
    `SampledRobustFixedTimeController` (1,000 steps, 0.7 s); in your own
    diagram both come from `diagrams.composition.AddTrackingController`.
    """

    def __init__(
        self,
        *,
        nominal: ReducedModel,
        pd_parameters: FixedTimePDParameters,
        observer_parameters: FixedTimeObserverParameters,
    ):
        super().__init__()
        nominal, pd_parameters, observer_parameters = ValidatedRobustArguments(
            nominal, pd_parameters, observer_parameters
        )
        builder = DiagramBuilder()
        self._controller = builder.AddSystem(
            FixedTimePDController(
                nominal=nominal, parameters=pd_parameters, compensate_disturbance=True
            )
        )
        self._observer = builder.AddSystem(
            FixedTimeDisturbanceObserver(
                nominal=nominal, parameters=observer_parameters
            )
        )
        controller, observer = self._controller, self._observer
        for name in ("q", "v", "q_d", "v_d", "a_d"):
            builder.ExportInput(controller.GetInputPort(name), name)
        for name in ("q", "v", "v_d", "a_d"):
            builder.ConnectInput(name, observer.GetInputPort(name))
        builder.Connect(controller.GetOutputPort("tau"), observer.GetInputPort("tau"))
        builder.Connect(
            observer.GetOutputPort("deltahat"), controller.GetInputPort("deltahat")
        )
        builder.ExportOutput(controller.GetOutputPort("tau"), "tau_c")
        builder.ExportOutput(observer.GetOutputPort("deltahat"), "deltahat")
        builder.ExportOutput(observer.GetOutputPort("vhat_e"), "vhat_e")
        builder.BuildInto(self)
        self.set_name("robust_fixed_time_controller")

    def get_controller(self) -> FixedTimePDController:
        return self._controller

    def get_observer(self) -> FixedTimeDisturbanceObserver:
        return self._observer

    def SetInitialEstimate(self, context: Context, *, vhat_e, deltahat) -> None:
        """Sets the observer state in `context` (this diagram's context)."""
        self._observer.SetInitialEstimate(
            self.GetMutableSubsystemContext(self._observer, context),
            vhat_e=vhat_e,
            deltahat=deltahat,
        )
