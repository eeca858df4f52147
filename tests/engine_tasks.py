"""Small task functions for tests/test_run_engine.py, importable by the spawned
workers (pytest puts tests/ on sys.path, which spawned processes inherit)."""

import os
import uuid
from pathlib import Path


def Square(*, x):
    return {"x": x, "square": x * x, "pair": (x, -x)}


def Fail(*, message):
    raise ValueError(message)


def NotADict(*, x):
    return [x]


def Die(*, code):
    # A worker that dies without raising, as a segfault would.
    os._exit(code)


def Counted(*, folder, name, value):
    """Leaves one file per call in `folder`, so that a test can count the calls."""
    Path(folder, f"{name}.{uuid.uuid4().hex}").touch()
    if value is None:
        raise RuntimeError(f"{name} has no value")
    return {"value": value}


def InterruptOnce(*, folder):
    """Raises KeyboardInterrupt (as Ctrl-C does) on its first call only."""
    marker = Path(folder, "interrupted")
    if not marker.exists():
        marker.touch()
        raise KeyboardInterrupt
    return {"interrupted": True}


def IntegrateConstant(*, rate, duration):
    """x(duration) of x' = rate, x(0) = 0, simulated by a Drake diagram built
    here, in the worker."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, Integrator

    builder = DiagramBuilder()
    source = builder.AddSystem(ConstantVectorSource([rate]))
    integrator = builder.AddSystem(Integrator(1))
    builder.Connect(source.get_output_port(), integrator.get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(duration)
    context = integrator.GetMyContextFromRoot(simulator.get_context())
    return {"x": float(context.get_continuous_state_vector()[0]), "pid": os.getpid()}


def Stamp(*, folder, name):
    """Appends `name` to folder/order, so that a test can tell the calls' order."""
    with open(Path(folder, "order"), "a") as file:
        file.write(f"{name}\n")
    return {"name": name}


def _EnvironmentError(kind):
    import errno

    from studies.engine.simulation import RunStoppedError
    from studies.engine.workers import CouldNotRunError

    return {
        "PermissionError": lambda: PermissionError(13, "Permission denied", "models"),
        "ENOSPC": lambda: OSError(errno.ENOSPC, "No space left on device"),
        "MemoryError": lambda: MemoryError(),
        "CouldNotRunError": lambda: CouldNotRunError("wall limit: 3 s"),
        "RunStoppedError": lambda: RunStoppedError("case1_robust: stopped after 3 s"),
    }[kind]()


def Flaky(*, folder, name, error):
    """Fails with the environment's `error` while folder/broken exists; leaves a
    file per call in `folder` (as Counted)."""
    Path(folder, f"{name}.{uuid.uuid4().hex}").touch()
    if Path(folder, "broken").exists():
        raise _EnvironmentError(error)
    return {"value": name}


def Exit(*, code):
    import sys

    sys.exit(code)


def Signal(*, name):
    """Ends its own process with signal `name` (SIGSEGV as a crash would)."""
    import signal
    import time

    os.kill(os.getpid(), getattr(signal, name))
    time.sleep(10)
    return {}


def Block(*, folder, name):
    """Writes folder/<name>.pid (atomically), then sleeps a minute."""
    import time

    partial = Path(folder, f".{name}.pid")
    partial.write_text(str(os.getpid()))
    partial.rename(Path(folder, f"{name}.pid"))
    time.sleep(60)
    return {"name": name}
