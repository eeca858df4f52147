import runpy as _runpy
from pathlib import Path as _Path

# Before anything imports the project's other packages: a same-named module of
# the working folder would be imported instead (studies/package_roots.py; run
# by its path, so that a shadowed studies is never imported).
_runpy.run_path(
    str(_Path(__file__).resolve().parents[1] / "studies" / "package_roots.py"),
    run_name="__project_package_check__",
)
