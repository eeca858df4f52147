"""One Monte Carlo run: its row from (seed, index) alone (RunOne), and the run
engine's task that computes it in a worker (RunTask, registered by its path
RUN_FUNCTION). A run that fails because of its inputs is a row; one that could
not run because of its environment raises RunEnvironmentError (the engine's
record is then never reused)."""

import os
import re
import tempfile
import time
import traceback
import warnings
from pathlib import Path

from studies.beyond.monte_carlo.configuration import N, ParseConfig, StudyConfig
from studies.beyond.monte_carlo.metrics import DivergenceMonitor, RunMetrics
from studies.beyond.monte_carlo.sampling import FlatInputs, SampleInputs
from studies.beyond.monte_carlo.scenario import RunScenario
from studies.engine.run_engine import CouldNotRunError

__all__ = [
    "RUN_FUNCTION",
    "MAX_WALL_VARIABLE",
    "RunEnvironmentError",
    "SetWallLimit",
    "RunOne",
    "RunTask",
]

#: The run function the engine imports in its workers.
RUN_FUNCTION = "studies.beyond.monte_carlo.run_one:RunTask"
#: The environment variable that gives the workers the wall limit per run (s):
#: it cannot change a result, so it is no part of the task's arguments (its
#: identity).
MAX_WALL_VARIABLE = "MONTE_CARLO_MAX_WALL"


class RunEnvironmentError(CouldNotRunError, RuntimeError):
    """A run that could not run because of its environment (the wall limit, an
    I/O error, memory), not because of its inputs: never a row, retried by the
    next study (the engine's CouldNotRunError: never stored)."""


def SetWallLimit(seconds: float) -> None:
    """Gives this process's runs the wall limit `seconds` (a Dask worker's, from
    the client: Client.run(SetWallLimit, seconds))."""
    os.environ[MAX_WALL_VARIABLE] = repr(float(seconds))


def _Failure(error: BaseException) -> str:
    if isinstance(error, SystemExit):
        # "Failure at <Drake header>:<line> in SetVelocities(): condition ...".
        where = re.sub(r"^Failure at \S+ in ", "", str(error))
        return f"Drake assertion: {where}".splitlines()[0]
    return f"{type(error).__name__}: {error}".splitlines()[0]


def _Simulate(scenario, config: StudyConfig, max_wall: float):
    """(result, warnings, divergence reason or None) of one run."""
    from diagrams.closed_loop import MakeClosedLoop, SimulateClosedLoop

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        loop = MakeClosedLoop(scenario)
        monitor = DivergenceMonitor(
            loop,
            bound=config.sections["metrics"]["divergence_bound"],
            duration=scenario.duration,
            max_wall=max_wall,
        )
        result = SimulateClosedLoop(loop, monitor=monitor)
    return result, [str(w.message) for w in caught], monitor.reason


def RunOne(
    seed: int,
    index: int,
    *,
    config: StudyConfig,
    controller: str = "sampled_robust",
    duration: float,
    models: Path,
    max_wall: float | None = None,
    keep_arrays: bool = False,
) -> dict:
    """Row `index` of study `seed`: its inputs (drawn from
    default_rng([seed, index])) and metrics. A run that fails (a parameter the
    model refuses, a Drake error, the wall limit) or diverges is a row with its
    status and reason (a Drake assertion included), never an exception; one
    stopped by the wall limit or by an I/O or memory error raises
    RunEnvironmentError. With keep_arrays, the row also has "arrays" (t, q,
    q_d, tau: for figures; not JSON-able)."""
    start, cpu = time.perf_counter(), time.process_time()
    inputs = SampleInputs(config, seed=seed, index=index)
    row = {"run_index": index, "seed": seed, "controller": controller,
           "duration": duration}  # fmt: skip
    row |= FlatInputs(inputs, controller=controller)
    max_wall = config.document["max_wall"] if max_wall is None else max_wall
    arrays = None
    try:
        scenario = RunScenario(config, inputs, controller=controller,
                               duration=duration, models=models)  # fmt: skip
        row["plant_model"] = Path(scenario.plant_model).name
        result, messages, diverged = _Simulate(scenario, config, max_wall)
        if diverged is None and not result.complete:
            raise RunEnvironmentError(f"wall limit: {result.stopped}")
        row |= RunMetrics(result, config, diverged)
        # Whether a limit was active: the command went beyond it at some time.
        row["saturation_reached"] = bool(row["saturated"]) and any(
            row[f"max_abs_tau_{i}"] > row[f"torque_limit_{i}"] for i in range(N)
        )
        row["warnings"] = " | ".join(sorted(set(messages)))
        if keep_arrays:
            arrays = {"t": result.t} | {
                k: result.signals[k] for k in ("q", "q_d", "tau")
            }
    except RunEnvironmentError:
        raise
    except (OSError, MemoryError) as error:
        raise RunEnvironmentError(_Failure(error)) from error
    except (Exception, SystemExit) as error:
        # pydrake raises a failed Drake assertion (a non-finite state from
        # inputs at overflow scale) as SystemExit: the run's failure, not an exit.
        reason = _Failure(error)
        row |= {"status": "failed", "settled": False, "reason": reason}
        row["traceback"] = "".join(traceback.format_exception(error)[-3:])
    row["wall_seconds"] = time.perf_counter() - start
    row["cpu_seconds"] = time.process_time() - cpu
    if keep_arrays:
        row["arrays"] = arrays
    return row


def RunTask(*, seed, index, config, controller, duration) -> dict:
    """The engine's task: RunOne from JSON arguments (`config` the parsed
    distributions document without its horizon and wall limit, which cannot
    change a row), its SDF in a folder of its own that is removed after it, its
    wall limit from MAX_WALL_VARIABLE (default: 600 s). The engine's run
    identity covers this package's modules."""
    max_wall = float(os.environ.get(MAX_WALL_VARIABLE, "600"))
    horizon = {"full": duration, "quick": duration}
    document = config | {"horizon": horizon, "max_wall": max_wall}
    try:
        models = tempfile.TemporaryDirectory(prefix="monte_carlo_models_")
    except OSError as error:
        raise RunEnvironmentError(_Failure(error)) from error
    with models:
        return RunOne(seed, index, config=ParseConfig(document),
                      controller=controller, duration=duration,
                      models=Path(models.name), max_wall=max_wall)  # fmt: skip
