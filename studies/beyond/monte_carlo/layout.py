"""What a Monte Carlo study is and where its outputs go: the content hash of its
configuration (ConfigurationHash), the prefix of its run records' keys in the
shared store (StudyNames: every record under its seed, controller, horizon
and configuration, so that studies that differ share a folder), and the folder
of its rows, summary and figures (OUT/monte_carlo/<label>/).
Neither the output folder's path nor the wall limit nor the worker count is
part of any of them: they cannot change a row."""

import copy
import hashlib
import json

from studies.beyond.monte_carlo.configuration import DEFAULT_CONFIG, LoadConfig

__all__ = [
    "SHARED_KEYS",
    "DEFAULT_STUDY",
    "TaskDocument",
    "ConfigurationHash",
    "HorizonLabel",
    "StudyNames",
]

#: The keys of a distributions file that cannot change a row: the wall limit,
#: and the horizons (the duration a run simulates is part of its identity).
SHARED_KEYS = ("horizon", "max_wall")
#: The study `make monte-carlo` runs (with the default file): its outputs are
#: also at the top of OUT/monte_carlo/, where the docs read them.
DEFAULT_STUDY = {"runs": 1000, "seed": 1, "controller": "sampled_robust",
                 "horizon": "full"}  # fmt: skip


def TaskDocument(config) -> dict:
    """The distributions document the workers receive: without SHARED_KEYS."""
    return {k: copy.deepcopy(v) for k, v in config.document.items()
            if k not in SHARED_KEYS}  # fmt: skip


def ConfigurationHash(config) -> str:
    """sha256 (hex) of the resolved configuration: the distributions document
    without SHARED_KEYS and the Scenario its overrides give (the defaults
    included), never the file's path."""
    from diagrams.scenario import DumpScenario, OverrideScenario, Scenario

    scenario = OverrideScenario(Scenario(), copy.deepcopy(config.document["scenario"]))
    text = json.dumps({"distributions": TaskDocument(config),
                       "scenario": DumpScenario(scenario)},
                      sort_keys=True, separators=(",", ":"))  # fmt: skip
    return hashlib.sha256(text.encode()).hexdigest()


def HorizonLabel(config, duration: float) -> str:
    """ "full" or "quick" for the file's horizons, else the seconds ("0.2s")."""
    for name in ("full", "quick"):
        if config.Horizon(quick=name == "quick") == duration:
            return name
    return f"{duration:g}s".replace("+", "")


def StudyNames(config, *, runs: int, seed: int, controller: str,
               duration: float) -> dict:  # fmt: skip
    """ "records": the prefix of the store keys of the study's runs (seed,
    controller, horizon, the first 12 hex digits of the configuration's hash;
    not the run count: a longer study reuses a shorter one's runs), "label":
    the folder name of its derived outputs (e.g.
    seed1_sampled_robust_1000runs_full_1a2b3c4d), "default": whether it is
    DEFAULT_STUDY with the default file's content."""
    horizon = HorizonLabel(config, duration)
    digest = ConfigurationHash(config)
    given = {"runs": runs, "seed": seed, "controller": controller,
             "horizon": horizon}  # fmt: skip
    default = given == DEFAULT_STUDY and digest == ConfigurationHash(
        LoadConfig(DEFAULT_CONFIG)
    )
    return {
        "records": f"seed{seed}_{controller}_{horizon}_{digest[:12]}",
        "label": f"seed{seed}_{controller}_{runs}runs_{horizon}_{digest[:8]}",
        "default": default,
    }
