"""Every file the parser reads for a model is checked and is part of a run's
identity (docs/reliability.md, "Model files"): the files an SDF <include>
pulls in and the meshes they name are found as Drake resolves them, their
inertias are checked, and editing any of them makes another run; a massless
body a joint moves is refused at load; another folder's models.py is never
imported in place of the project's package."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder

from diagrams.scenario import Scenario
from models import (
    PLANAR_ACTUAL_SDF,
    PLANAR_NOMINAL_SDF,
    SPATIAL_ACTUAL_URDF,
    SPATIAL_NOMINAL_SDF,
)
from models.model_files import ModelFileError, ModelFiles
from studies.engine import run_store
from systems.free_flying_plant import AddFreeFlyingPlant, MakeFreeFlyingPlant
from systems.reduced_model_factory import LoadReducedModel

PROJECT = Path(__file__).resolve().parent.parent

_EXTRA = """<?xml version="1.0"?>
<sdf version="1.9">
  <model name="extra">
    <link name="extra_link">
      <pose>1.5 0 0 0 0 0</pose>
      <inertial>
        <mass>{mass}</mass>
        <inertia><ixx>0.1</ixx><iyy>0.1</iyy><izz>0.1</izz>
          <ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia>
      </inertial>{visual}
    </link>
  </model>
</sdf>
"""
_MESH_VISUAL = """
      <visual name="extra_visual">
        <geometry><mesh><uri>extra.obj</uri></mesh></geometry>
      </visual>"""
_OBJ = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n"


def _with_merged_include(tmp_path: Path, uri: str, *, mass="2.0", visual="") -> Path:
    """The planar nominal model with a link of another file merged in (welded
    to link_2); returns the including file."""
    (tmp_path / "extra.sdf").write_text(_EXTRA.format(mass=mass, visual=visual))
    (tmp_path / "extra.obj").write_text(_OBJ)
    text = Path(PLANAR_NOMINAL_SDF).read_text()
    include = f"""
    <include merge="true"><uri>{uri}</uri></include>
    <joint name="extra_weld" type="fixed">
      <parent>link_2</parent><child>extra_link</child>
    </joint>
  </model>"""
    top = tmp_path / "with_include.sdf"
    top.write_text(text.replace("\n  </model>", include, 1))
    return top


@pytest.mark.parametrize("form", ["absolute", "relative", "file"])
def test_an_included_file_is_found_where_drake_finds_it(tmp_path, monkeypatch, form):
    monkeypatch.chdir(tmp_path)  # Drake takes a relative include from here.
    uri = {
        "absolute": str(tmp_path / "extra.sdf"),
        "relative": "extra.sdf",
        "file": f"file://{tmp_path / 'extra.sdf'}",
    }[form]
    top = _with_merged_include(tmp_path, uri, visual=_MESH_VISUAL)
    found = [path.resolve() for path in ModelFiles(top)]
    assert found == [top, tmp_path / "extra.sdf", tmp_path / "extra.obj"]
    plant = MakeFreeFlyingPlant(top).plant  # Drake reads the same include.
    assert plant.GetBodyByName("extra_link").default_mass() == 2.0


_LEAF_URDF = """<?xml version="1.0"?>
<robot name="leaf">
  <link name="leaf_link">
    <inertial>
      <mass value="1.0"/>
      <inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual><geometry><mesh filename="leaf.obj"/></geometry></visual>
  </link>
</robot>
"""


def test_meshes_are_found_where_drake_finds_them(tmp_path):
    """A relative mesh URI of an included SDF file is taken from the folder of
    the file Drake was given, one of a URDF file from the URDF's folder."""
    sub = tmp_path / "sub"
    sub.mkdir()
    (sub / "leaf.urdf").write_text(_LEAF_URDF)
    (sub / "leaf.obj").write_text(_OBJ)
    top = _with_merged_include(tmp_path, str(sub / "extra.sdf"), visual=_MESH_VISUAL)
    extra = (tmp_path / "extra.sdf").read_text()
    (tmp_path / "extra.sdf").unlink()
    (sub / "extra.sdf").write_text(
        extra.replace(
            "  </model>",
            f"""    <include merge="true"><uri>{sub / "leaf.urdf"}</uri></include>
    <joint name="leaf_weld" type="fixed">
      <parent>extra_link</parent><child>leaf_link</child>
    </joint>
  </model>""",
        )
    )
    assert ModelFiles(top) == [
        top, sub / "extra.sdf", tmp_path / "extra.obj", sub / "leaf.urdf",
        sub / "leaf.obj",
    ]  # fmt: skip
    loaded = AddFreeFlyingPlant(DiagramBuilder(), model_path=top, with_scene_graph=True)
    # The four boxes of the planar model and the two meshes.
    assert loaded.scene_graph.model_inspector().num_geometries() == 6
    # Beside the included SDF file only, Drake does not find the mesh.
    (tmp_path / "extra.obj").rename(sub / "extra.obj")
    with pytest.raises(ModelFileError, match=r"mesh 'extra.obj'.*not a file"):
        ModelFiles(top)
    with pytest.raises(RuntimeError, match="extra.obj"):
        plant, _ = AddMultibodyPlantSceneGraph(DiagramBuilder(), time_step=0.0)
        Parser(plant).AddModels(str(top))


def test_an_include_that_names_no_file_is_refused_by_name(tmp_path, monkeypatch):
    monkeypatch.chdir(PROJECT)
    top = _with_merged_include(tmp_path, "extra.sdf")  # not in the working folder
    with pytest.raises(ModelFileError, match=r"with_include.sdf.*include 'extra.sdf'"):
        ModelFiles(top)
    with pytest.raises(ValueError, match=r"include 'extra.sdf'.*not a file"):
        MakeFreeFlyingPlant(top)


def test_an_included_link_with_a_negative_mass_is_refused(tmp_path):
    """Drake only warns about it and simulates a substitute mass of about 1 kg."""
    top = _with_merged_include(tmp_path, str(tmp_path / "extra.sdf"), mass="-7.2")
    expected = (
        f"SDF file {re.escape(repr(str(tmp_path / 'extra.sdf')))}, link "
        r"'extra_link' of model 'extra' has mass -7.2; expected a finite mass > 0"
    )
    with pytest.raises(ValueError, match=expected):
        MakeFreeFlyingPlant(top)
    with pytest.raises(ValueError, match=expected):
        LoadReducedModel(str(top))


def test_an_included_link_with_a_non_physical_inertia_is_refused(tmp_path):
    top = _with_merged_include(tmp_path, str(tmp_path / "extra.sdf"))
    extra = tmp_path / "extra.sdf"
    extra.write_text(extra.read_text().replace("<izz>0.1</izz>", "<izz>0.3</izz>"))
    with pytest.raises(ValueError, match=r"extra.sdf', link 'extra_link'.*triangle"):
        MakeFreeFlyingPlant(top)


def test_an_edited_included_file_or_mesh_changes_the_run_identity(tmp_path):
    top = _with_merged_include(
        tmp_path, str(tmp_path / "extra.sdf"), visual=_MESH_VISUAL
    )
    scenario = Scenario(plant_model=str(top))
    first = run_store.Identify("run", scenario)
    plant = first.model_hashes["plant_model"]
    assert [file["path"] for file in plant["files"]] == [
        str(top), str(tmp_path / "extra.sdf"), str(tmp_path / "extra.obj")
    ]  # fmt: skip
    assert all(len(file["sha256"]) == 64 for file in plant["files"])
    assert run_store.Identify("run", scenario).key == first.key
    extra = tmp_path / "extra.sdf"
    extra.write_text(extra.read_text().replace("<mass>2.0</mass>", "<mass>2.5</mass>"))
    second = run_store.Identify("run", scenario)
    assert second.key != first.key
    assert second.model_hashes["plant_model"]["sha256"] != plant["sha256"]
    (tmp_path / "extra.obj").write_text(_OBJ.replace("v 1 0 0", "v 2 0 0"))
    third = run_store.Identify("run", scenario)
    assert third.key not in (first.key, second.key)


def test_a_packaged_model_is_one_file_hashed_by_its_content():
    hashes = run_store.ModelHashes(Scenario())
    for role, path in (
        ("plant_model", PLANAR_ACTUAL_SDF),
        ("controller_model", PLANAR_NOMINAL_SDF),
    ):
        (file,) = hashes[role]["files"]
        assert file == {"path": path, "sha256": run_store._FileHash(Path(path))}
        assert hashes[role]["path"] == path
    assert ModelFiles(SPATIAL_NOMINAL_SDF) == [Path(SPATIAL_NOMINAL_SDF)]


def _urdf_without_inertial(tmp_path: Path, *links: str) -> Path:
    text = Path(SPATIAL_ACTUAL_URDF).read_text()
    for link in links:
        text, count = re.subn(
            rf'(<link name="{link}">\s*)<inertial>.*?</inertial>',
            r"\1",
            text,
            flags=re.S,
        )
        assert count == 1
    path = tmp_path / f"without_{'_'.join(links)}.urdf"
    path.write_text(text)
    return path


@pytest.mark.parametrize("links", [("link_7", "target"), ("base",), ("link_3",)])
def test_a_urdf_link_without_inertial_that_a_joint_moves_is_refused(tmp_path, links):
    """The first two load today with a singular mass matrix (joint 7, or the
    base's rotation about joint 1's axis, moves no mass); a massless link that a
    joint moves is refused even where the links beyond it keep the matrix
    regular, as for link_3."""
    path = _urdf_without_inertial(tmp_path, *links)
    expected = (
        f"model file {re.escape(repr(str(path)))}, link '{links[0]}' has no mass "
        r".*reduced dynamics needs every body that a joint moves to have mass"
    )
    with pytest.raises(ValueError, match=expected):
        LoadReducedModel(str(path), base_joint="rpy")


def test_a_massless_urdf_link_welded_to_one_with_mass_is_accepted(tmp_path):
    path = _urdf_without_inertial(tmp_path, "target")
    model = LoadReducedModel(str(path), base_joint="rpy")
    assert model.plant().GetBodyByName("target").default_mass() == 0.0


_SHADOWING_MODELS = """\
from pathlib import Path
Path(__file__).with_name("foreign_code_ran").write_text("yes")
from studies.engine import run_store
"""


@pytest.mark.parametrize(
    "shadow, statement",
    [
        ("models.py", "import studies.engine.run_store"),
        ("models.py", "import diagrams.closed_loop"),
        ("models/__init__.py", "import systems.reduced_model_factory"),
        ("systems/__init__.py", "import studies.engine.common"),
    ],
)
def test_a_same_named_module_in_the_working_folder_is_refused(
    tmp_path, shadow, statement
):
    target = tmp_path / shadow
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text(_SHADOWING_MODELS)
    result = subprocess.run(
        [sys.executable, "-c", statement],
        cwd=tmp_path,
        env=dict(os.environ, PYTHONPATH=str(PROJECT)),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 1
    last = result.stderr.strip().splitlines()[-1]
    assert last.startswith("ImportError: ")
    assert repr(str(target)) in last and "run from another folder" in last
    assert not (target.parent / "foreign_code_ran").exists()
    assert "circular" not in result.stderr


def test_the_project_imports_from_any_other_folder(tmp_path):
    result = subprocess.run(
        [sys.executable, "-c", "import studies.engine.common, diagrams, systems"],
        cwd=tmp_path,
        env=dict(os.environ, PYTHONPATH=str(PROJECT)),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 0, result.stderr
