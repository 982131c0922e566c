"""Loading objects from mesh files: analytic mass properties, repair, round trips, rejections."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from drake_grasp.objects import (
    DEFAULT_DENSITY_KG_PER_M3,
    GraspObject,
    MeshError,
    export_object,
    load_object,
)

CUBE_SIDE_M = 0.1
p_WCubeCenter = np.array([0.3, -0.2, 0.05])


def cube_mesh() -> trimesh.Trimesh:
    """A 0.1 m cube centred at p_WCubeCenter (off the origin, to catch any re-centring)."""
    cube = trimesh.creation.box((CUBE_SIDE_M, CUBE_SIDE_M, CUBE_SIDE_M))
    cube.apply_translation(p_WCubeCenter)
    return cube


def write_obj(path: Path, vertices, faces) -> Path:
    """Write a Wavefront OBJ by hand (1-based face indices), so that nothing is repaired."""
    lines = [f"v {x:.17g} {y:.17g} {z:.17g}" for x, y, z in np.asarray(vertices, dtype=float)]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in np.asarray(faces)]
    path.write_text("\n".join(lines) + "\n")
    return path


def assert_is_the_cube(obj: GraspObject, mass: float) -> None:
    """Mass properties of a uniform 0.1 m cube of ``mass`` centred at p_WCubeCenter."""
    expected_moment = mass * (CUBE_SIDE_M**2 + CUBE_SIDE_M**2) / 12.0
    assert obj.mass == pytest.approx(mass)
    np.testing.assert_allclose(obj.com, p_WCubeCenter, atol=1e-12)
    np.testing.assert_allclose(obj.inertia, expected_moment * np.eye(3), atol=1e-12)
    assert obj.volume == pytest.approx(CUBE_SIDE_M**3, rel=1e-9)
    assert obj.mesh.is_watertight and obj.mesh.is_winding_consistent


def test_cube_file_gets_analytic_mass_properties(tmp_path):
    path = cube_mesh().export(tmp_path / "cube.obj")
    obj = load_object(tmp_path / "cube.obj", mass=2.0)
    assert path is not None
    assert_is_the_cube(obj, mass=2.0)
    assert obj.inertia[0, 0] == pytest.approx(2.0 * (0.1**2 + 0.1**2) / 12.0)
    np.testing.assert_allclose(obj.bounds, cube_mesh().bounds)  # used where it is
    assert obj.name == "cube" and obj.category == "custom" and obj.seed is None
    assert obj.source == str(tmp_path / "cube.obj") and obj.friction == pytest.approx(0.4)
    assert obj.parameters == {}


def test_file_without_mass_uses_the_default_density(tmp_path):
    cube_mesh().export(tmp_path / "cube.stl")
    obj = load_object(str(tmp_path / "cube.stl"))
    assert obj.mass == pytest.approx(DEFAULT_DENSITY_KG_PER_M3 * CUBE_SIDE_M**3)
    assert load_object(tmp_path / "cube.stl", density=1000.0).mass == pytest.approx(1.0)


def test_file_overrides_friction_and_scale(tmp_path):
    cube_mesh().export(tmp_path / "cube.ply")
    obj = load_object(tmp_path / "cube.ply", mass=1.0, friction=0.8, scale=2.0)
    assert obj.friction == 0.8 and obj.scale == 2.0
    # PLY stores float32 coordinates: compare to float32 precision.
    np.testing.assert_allclose(obj.extents, [0.2, 0.2, 0.2], rtol=1e-6)
    np.testing.assert_allclose(obj.com, 2.0 * p_WCubeCenter, rtol=1e-6)
    np.testing.assert_allclose(np.diag(obj.inertia), 1.0 * 2 * 0.2**2 / 12.0, rtol=1e-6)


def test_millimetre_file_loads_with_scale(tmp_path):
    cube_in_mm = cube_mesh()
    cube_in_mm.apply_scale(1000.0)
    cube_in_mm.export(tmp_path / "cube_mm.stl")
    assert_is_the_cube(load_object(tmp_path / "cube_mm.stl", mass=2.0, scale=0.001), mass=2.0)


def test_path_detection_accepts_paths_separators_and_extensions(tmp_path, monkeypatch):
    cube_mesh().export(tmp_path / "cube.off")
    monkeypatch.chdir(tmp_path)
    for spelling in ("cube.off", "./cube.off", Path("cube.off"), tmp_path / "cube.off"):
        assert load_object(spelling, mass=2.0).volume == pytest.approx(1e-3)


@pytest.mark.parametrize("suffix", [".obj", ".stl", ".ply", ".off", ".glb"])
def test_export_then_load_round_trips_a_library_object(tmp_path, suffix):
    original = load_object("bucket", seed=4)
    written = export_object(original, tmp_path / "out" / f"bucket{suffix}")
    assert written == tmp_path / "out" / f"bucket{suffix}"
    assert [path.name for path in written.parent.iterdir()] == [written.name]  # no temporaries
    loaded = load_object(written, mass=original.mass, friction=original.friction)
    assert len(loaded.mesh.faces) == len(original.mesh.faces)
    assert loaded.volume == pytest.approx(original.volume, rel=1e-6)
    np.testing.assert_allclose(loaded.com, original.com, atol=1e-6)
    np.testing.assert_allclose(loaded.inertia, original.inertia, rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(loaded.bounds, original.bounds, atol=1e-6)


def test_export_replaces_an_existing_file_and_rejects_unknown_formats(tmp_path):
    target = tmp_path / "object.stl"
    target.write_text("old contents")
    export_object(load_object("tray", seed=0), target)
    assert load_object(target).mesh.is_watertight
    with pytest.raises(MeshError, match="unsupported format '.xyz'"):
        export_object(load_object("tray", seed=0), tmp_path / "object.xyz")


def test_glb_scene_with_several_nodes_is_concatenated(tmp_path):
    scene = trimesh.Scene()
    scene.add_geometry(trimesh.creation.box((0.1, 0.1, 0.1)), node_name="left")
    scene.add_geometry(
        trimesh.creation.box((0.1, 0.1, 0.1)),
        node_name="right",
        transform=trimesh.transformations.translation_matrix([0.5, 0.0, 0.0]),
    )
    scene.export(tmp_path / "pair.glb")
    obj = load_object(tmp_path / "pair.glb", mass=2.0)
    assert obj.volume == pytest.approx(2e-3)
    np.testing.assert_allclose(obj.com, [0.25, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(obj.extents, [0.6, 0.1, 0.1])


# Repairable meshes load, with the cube's exact mass properties.


def test_triangle_soup_with_duplicated_vertices_is_merged(tmp_path):
    cube = cube_mesh()
    soup_vertices = cube.triangles.reshape(-1, 3)
    soup_faces = np.arange(len(soup_vertices)).reshape(-1, 3)
    write_obj(tmp_path / "soup.obj", soup_vertices, soup_faces)
    assert_is_the_cube(load_object(tmp_path / "soup.obj", mass=2.0), mass=2.0)


def test_some_flipped_faces_are_re_oriented(tmp_path):
    cube = cube_mesh()
    faces = cube.faces.copy()
    faces[:4] = faces[:4, ::-1]
    write_obj(tmp_path / "flipped.obj", cube.vertices, faces)
    assert_is_the_cube(load_object(tmp_path / "flipped.obj", mass=2.0), mass=2.0)


def test_inside_out_mesh_is_inverted(tmp_path):
    cube = cube_mesh()
    write_obj(tmp_path / "inverted.obj", cube.vertices, cube.faces[:, ::-1])
    assert_is_the_cube(load_object(tmp_path / "inverted.obj", mass=2.0), mass=2.0)


def test_small_hole_and_duplicate_and_degenerate_faces_are_repaired(tmp_path):
    cube = cube_mesh()
    faces = np.vstack([cube.faces[1:], cube.faces[2:3], [[0, 0, 1]]])  # hole, duplicate, sliver
    write_obj(tmp_path / "damaged.obj", cube.vertices, faces)
    assert_is_the_cube(load_object(tmp_path / "damaged.obj", mass=2.0), mass=2.0)


# Meshes that cannot be used are rejected; the message names the file and the problem.


def write_open_tube(path: Path) -> None:
    tube = trimesh.creation.cylinder(radius=0.1, height=0.3, sections=32)
    side_faces = tube.faces[np.abs(tube.face_normals[:, 2]) < 0.5]
    write_obj(path, tube.vertices, side_faces)


def write_flat_tetrahedron(path: Path) -> None:
    write_obj(
        path,
        [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]],
        [[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]],
    )


def write_cube_with_nan(path: Path) -> None:
    cube = cube_mesh()
    vertices = cube.vertices.copy()
    vertices[3] = [np.nan, 0.0, np.inf]
    write_obj(path, vertices, cube.faces)


def write_millimetre_chair(path: Path) -> None:
    trimesh.creation.box((450.0, 420.0, 812.0)).export(path)


def write_text(text: str):
    return lambda path: path.write_text(text)


BAD_FILE_CASES = [
    pytest.param("absent_chair.obj", None, "does not exist", id="missing"),
    pytest.param("empty.obj", write_text(""), "is empty", id="empty"),
    pytest.param("broken.ply", write_text("not a ply\n1 2 3\n"), "could not be read", id="ply"),
    pytest.param("broken.obj", write_text("v a b c\nf 1 2 3\n"), "could not be read", id="obj"),
    pytest.param(
        "broken.glb", lambda path: path.write_bytes(b"glTF\x02junk"), "could not be read", id="glb"
    ),
    pytest.param("points.obj", write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n"), "no faces", id="points"),
    pytest.param("nan_cube.obj", write_cube_with_nan, "non-finite", id="non-finite"),
    pytest.param("flat.obj", write_flat_tetrahedron, "zero volume", id="zero-volume"),
    pytest.param("open_tube.obj", write_open_tube, "not watertight", id="not-watertight"),
    pytest.param(
        "chair.stl",
        write_millimetre_chair,
        "is in millimetres (largest extent 812.0); pass scale=0.001",
        id="millimetres",
    ),
    pytest.param("chair.xyz", write_text("1 2 3\n"), "unsupported format '.xyz'", id="format"),
]


@pytest.mark.parametrize(("file_name", "write", "problem"), BAD_FILE_CASES)
def test_unusable_file_is_rejected_naming_file_and_problem(tmp_path, file_name, write, problem):
    path = tmp_path / file_name
    if write is not None:
        write(path)
    with pytest.raises(MeshError) as raised:
        load_object(path)
    assert file_name in str(raised.value)
    assert problem in str(raised.value)


def test_millimetre_check_applies_after_an_explicit_scale(tmp_path):
    write_millimetre_chair(tmp_path / "chair.stl")
    with pytest.raises(MeshError, match=r"after scale=0\.01.*scale=1e-05"):
        load_object(tmp_path / "chair.stl", scale=0.01)


@pytest.mark.parametrize(
    ("keyword", "value"),
    [("mass", 0.0), ("mass", float("inf")), ("friction", -0.1), ("scale", float("nan")),
     ("density", 0.0)],
)  # fmt: skip
def test_bad_values_for_a_file_name_the_argument(tmp_path, keyword, value):
    cube_mesh().export(tmp_path / "cube.obj")
    with pytest.raises(MeshError, match=keyword):
        load_object(tmp_path / "cube.obj", **{keyword: value})


def test_mesh_error_is_a_value_error():
    assert issubclass(MeshError, ValueError)


def test_grasp_object_rejects_an_open_mesh():
    cube = cube_mesh()
    open_box = trimesh.Trimesh(cube.vertices, cube.faces[2:], process=False)
    with pytest.raises(MeshError, match="not watertight"):
        GraspObject.from_mesh(open_box, name="open_box", mass=1.0)


def test_with_mass_keeps_the_com_and_scales_the_inertia():
    obj = load_object("bucket", seed=0)
    heavier = obj.with_mass(3.0 * obj.mass)
    np.testing.assert_array_equal(heavier.com, obj.com)
    np.testing.assert_allclose(heavier.inertia, 3.0 * obj.inertia)
    with pytest.raises(ValueError, match="mass"):
        obj.with_mass(-1.0)
