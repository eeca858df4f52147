from pathlib import Path as _Path

from studies.package_roots import CheckProjectPackages as _CheckProjectPackages

# Before anything imports models, systems or diagrams: a same-named module of
# the working folder would be imported instead (studies/package_roots.py).
_CheckProjectPackages(_Path(__file__).resolve().parents[1])
