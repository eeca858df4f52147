"""Every file Drake's parser reads for a model: the SDF or URDF file itself, the
files its SDF ``<include>`` elements pull in (recursively, merged or not) and
the meshes any of them names.

URIs are resolved as Drake 1.51.1 resolves them (checked against its parser):

- ``package://`` and ``model://`` through Drake's default package map (the
  packages ``drake`` and ``drake_models``; a project file names no other);
- ``file://`` and absolute paths as they are;
- a relative ``<include>`` URI against the working folder (sdformat's rule: the
  including file's folder is not searched);
- a relative mesh URI of a URDF file against that file's folder, of an SDF file
  (included ones too) against the folder of the model file Drake was given;
- an include URI that names a folder: the file its ``model.config`` names, or
  ``model.sdf`` there.

A URI that resolves to no file is refused here, naming the file and the URI
(Drake would refuse the include too, and the mesh as soon as it is drawn).
"""

import xml.etree.ElementTree as ET
from pathlib import Path

__all__ = ["ModelFileError", "ModelFiles", "ResolveModelUri"]


class ModelFileError(ValueError):
    """A model file names a file that does not exist or cannot be read."""


def _PackageUrl(uri: str, where: str) -> Path:
    from pydrake.multibody.parsing import PackageMap

    try:
        return Path(PackageMap().ResolveUrl(uri))
    except RuntimeError as error:
        raise ModelFileError(f"{where}: cannot resolve {uri!r}: {error}") from None


def _ModelConfigFile(folder: Path, where: str) -> Path:
    """The SDF file of the model folder `folder`, as sdformat picks it."""
    config = folder / "model.config"
    if config.is_file():
        try:
            named = ET.parse(config).getroot().findtext("sdf")
        except ET.ParseError as error:
            raise ModelFileError(f"{where}: {str(config)!r}: {error}") from None
        if named and named.strip():
            return folder / named.strip()
    return folder / "model.sdf"


def ResolveModelUri(uri: str, *, named_by: Path, kind: str, top: Path) -> Path:
    """The file that the URI `uri`, named by the file `named_by` of the model
    file `top` as a `kind` ("include" or "mesh"), resolves to; ModelFileError
    if none."""
    uri = uri.strip()
    where = f"model file {str(named_by)!r} ({kind} {uri!r})"
    if uri.startswith("file://"):
        path = Path(uri[len("file://") :])
    elif "://" in uri:
        path = _PackageUrl(uri, where)
    elif Path(uri).is_absolute():
        path = Path(uri)
    elif kind == "include":
        path = Path.cwd() / uri
    elif named_by.suffix.lower() == ".urdf":
        path = named_by.parent / uri
    else:
        path = top.parent / uri
    if kind == "include" and path.is_dir():
        path = _ModelConfigFile(path, where)
    if not path.is_file():
        raise ModelFileError(
            f"{where}: resolves to {str(path)!r}, which is not a file (relative "
            "include URIs are taken from the working folder, relative mesh URIs "
            "from the URDF's folder or the top SDF file's)"
        )
    return path


def _NamedFiles(root: ET.Element) -> list[tuple[str, str]]:
    """(kind, uri) of every include and mesh that the XML `root` names."""
    named = []
    for element in root.iter():
        if element.tag == "include":
            uri = element.findtext("uri")
            if uri and uri.strip():
                named.append(("include", uri))
        elif element.tag == "mesh":
            # SDF: <mesh><uri>; URDF: <mesh filename="..."/>.
            uri = element.get("filename") or element.findtext("uri")
            if uri and uri.strip():
                named.append(("mesh", uri))
    return named


def ModelFiles(path) -> list[Path]:
    """The model file `path` and every file it pulls in, in the order the
    parser meets them, each once."""
    top = Path(path)
    files, seen, pending = [], set(), [top]
    while pending:
        current = pending.pop(0)
        if current.resolve() in seen:
            continue
        files.append(current)
        seen.add(current.resolve())
        if current.suffix.lower() not in (".sdf", ".urdf"):
            continue  # a mesh
        try:
            root = ET.parse(current).getroot()
        except (OSError, ET.ParseError) as error:
            raise ModelFileError(
                f"model file {str(current)!r} cannot be read: {error}"
            ) from None
        named = [
            ResolveModelUri(uri, named_by=current, kind=kind, top=top)
            for kind, uri in _NamedFiles(root)
        ]
        pending[:0] = named
    return files
