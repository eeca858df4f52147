"""SDF and URDF models of the benchmarks and the paths to them."""

import os
from pathlib import Path

__all__ = [
    "MODELS_DIR",
    "PLANAR_NOMINAL_SDF",
    "PLANAR_ACTUAL_SDF",
    "SPATIAL_NOMINAL_SDF",
    "SPATIAL_NOMINAL_URDF",
    "SPATIAL_ACTUAL_SDF",
    "SPATIAL_ACTUAL_URDF",
    "ResolveModelPath",
    "WriteGeneratedModels",
]

MODELS_DIR = Path(__file__).resolve().parent

#: The controller's (nominal) model of the paper's planar two-link free flyer.
PLANAR_NOMINAL_SDF = str(MODELS_DIR / "planar_free_flyer_nominal.sdf")
#: The simulated (actual) plant of the paper's planar two-link free flyer.
PLANAR_ACTUAL_SDF = str(MODELS_DIR / "planar_free_flyer_actual.sdf")
#: The controller's (nominal) model of the spatial free flyer (satellite base,
#: 7-joint arm, captured target), as SDF and as URDF.
SPATIAL_NOMINAL_SDF = str(MODELS_DIR / "spatial_free_flyer_nominal.sdf")
SPATIAL_NOMINAL_URDF = str(MODELS_DIR / "spatial_free_flyer_nominal.urdf")
#: The simulated (actual) plant of the spatial free flyer, as SDF and as URDF.
SPATIAL_ACTUAL_SDF = str(MODELS_DIR / "spatial_free_flyer_actual.sdf")
SPATIAL_ACTUAL_URDF = str(MODELS_DIR / "spatial_free_flyer_actual.urdf")


def ResolveModelPath(name: str) -> str:
    """Returns `name` as an existing file path.

    A bare file name (e.g. ``planar_free_flyer_actual.sdf``) that names a packaged
    model is that model, in this package's directory, wherever the program runs
    (a same-named file in the current directory does not replace it; give
    ``./name.sdf`` for that). Any other bare name or path is taken as given.
    """
    path = Path(name)
    # The raw string, not the Path: Path("./x.sdf") would drop the "./".
    if "/" not in name and os.sep not in name:
        packaged = MODELS_DIR / name
        if packaged.is_file():
            return str(packaged)
    if not path.is_file():
        raise FileNotFoundError(
            f"model file {name!r} not found (looked at {str(path)!r}); give an "
            "existing SDF or URDF path or the name of a file in models/"
        )
    return str(path)


def WriteGeneratedModels(description: str, targets: dict) -> None:
    """The command line of a model generator: writes each of `targets` (path ->
    text) and says so."""
    import argparse

    argparse.ArgumentParser(description=description).parse_args()
    for path, text in targets.items():
        Path(path).write_text(text)
        print(f"wrote {path}")
