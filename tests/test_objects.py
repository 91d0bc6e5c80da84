"""Objects stage: primitives, repair and refusal, decomposition, mass properties."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from task_compiler.errors import MeshError
from task_compiler.objects import inertia
from task_compiler.objects.build import build_object, load_object
from task_compiler.objects.decompose import decompose
from task_compiler.objects.mesh import load_mesh, repair_mesh
from task_compiler.objects.primitives import build_primitive
from task_compiler.types import ObjectSpec

PRIMITIVES = {
    "sphere": ({"radius": 0.04}, 4 / 3 * np.pi * 0.04**3),
    "box": ({"size": [0.06, 0.158, 0.21]}, 0.06 * 0.158 * 0.21),
    "cylinder": ({"radius": 0.051, "height": 0.14}, np.pi * 0.051**2 * 0.14),
    "capsule": ({"radius": 0.02, "length": 0.08}, np.pi * 0.02**2 * 0.08 + 4 / 3 * np.pi * 0.02**3),
    "torus": ({"major_radius": 0.05, "minor_radius": 0.015}, 2 * np.pi**2 * 0.05 * 0.015**2),
    "pyramid": ({"base": [0.08, 0.06], "height": 0.07}, 0.08 * 0.06 * 0.07 / 3),
    "cup": ({"radius": 0.04, "height": 0.09, "wall": 0.006}, np.pi * 0.04**2 * 0.09 - np.pi * 0.034**2 * 0.084),
}


@pytest.mark.parametrize("shape", sorted(PRIMITIVES))
def test_primitives_watertight_centred_and_close_to_analytic_volume(shape):
    params, volume = PRIMITIVES[shape]
    m = build_primitive(ObjectSpec(name=shape, shape=shape, params=params))
    assert m.is_watertight and m.is_winding_consistent and m.volume > 0
    lo, hi = m.bounds
    assert np.allclose((lo + hi) / 2, 0, atol=1e-9)
    assert m.volume == pytest.approx(volume, rel=0.01)  # tessellation error below 1 %


@pytest.mark.slow
@pytest.mark.parametrize("shape", ["sphere", "box", "cylinder", "torus", "cup"])
def test_decomposed_object_mass_within_3_percent_of_exact(shape, tmp_path):
    """The mass written into the scene equals trimesh's exact mass (default mass_from = mesh),
    and the decomposed hulls are convex and cover the object."""
    from task_compiler.bundle.scene import build_scene
    from task_compiler.robots import get_robot
    from task_compiler.types import ControlSettings

    params, _ = PRIMITIVES[shape]
    spec = ObjectSpec(name=shape, shape=shape, params=params, threshold=0.1)
    info = build_object(spec, tmp_path / "obj")
    exact = build_primitive(spec)
    exact.density = 1250.0
    robot = get_robot("adroit")
    scene, _ = build_scene(robot, info, tmp_path / "obj", ControlSettings(), np.zeros(robot.nq), np.array([0, 0, 0.2, 1, 0, 0, 0]))
    model = scene.compile()
    body_mass = model.body_mass[model.body("object").id]
    assert body_mass == pytest.approx(exact.mass, rel=0.03)
    assert info["mass_properties"]["density"] == pytest.approx(1250.0, rel=1e-6)
    # every part convex; hulls together at least as big as the object (they cover it)
    for part in info["parts"]:
        h = trimesh.load(tmp_path / "obj" / part["file"])
        assert h.is_convex
    assert info["hulls_volume"] >= info["exact_volume"] * 0.99


@pytest.mark.slow
def test_hulls_mode_overestimates_concave_cup(tmp_path):
    spec = ObjectSpec(name="cup", shape="cup", params=PRIMITIVES["cup"][0], mass_from="hulls", threshold=0.1)
    info = build_object(spec, tmp_path / "o")
    assert info["mass_properties"]["mass"] == pytest.approx(info["hulls_mass"])
    assert info["hulls_mass"] > 1.05 * info["exact_mesh_mass"]  # TCDM's way sums overlapping hulls


def test_measured_mass_scales_inertia(tmp_path):
    box = ObjectSpec(name="b", shape="box", params={"size": [0.1, 0.2, 0.3]}, mass=0.5)
    info = build_object(box, tmp_path / "o")
    mp = info["mass_properties"]
    assert mp["mass"] == 0.5
    assert mp["inertia"][0] == pytest.approx(0.5 / 12 * (0.2**2 + 0.3**2), rel=1e-6)
    assert load_object(tmp_path / "o") == info


def test_parallel_axis_combination_matches_single_body():
    box = trimesh.creation.box(extents=[0.2, 0.1, 0.1])
    halves = [trimesh.creation.box(extents=[0.1, 0.1, 0.1]).apply_translation([s * 0.05, 0, 0]) for s in (-1, 1)]
    whole, parts = inertia.from_mesh(box, 1000), inertia.from_parts(halves, 1000)
    assert parts.mass == pytest.approx(whole.mass)
    assert np.allclose(parts.inertia, whole.inertia, atol=1e-12)


def test_repair_merges_and_fixes_winding():
    m = trimesh.creation.box(extents=[0.1, 0.1, 0.1])
    soup = trimesh.Trimesh(m.triangles.reshape(-1, 3), np.arange(36).reshape(-1, 3), process=False)  # unmerged vertices
    soup.faces[0] = soup.faces[0][::-1]  # one flipped face
    fixed, rep = repair_mesh(soup)
    assert rep.merged_vertices == 36 - 8 and rep.flipped_winding
    assert fixed.is_watertight and fixed.volume == pytest.approx(0.001)


def test_non_watertight_mesh_refused(tmp_path):
    # fill_holes closes a single missing triangle pair, so cut a large hole in a sphere
    s = trimesh.creation.icosphere(subdivisions=3, radius=0.05)
    s.update_faces(s.triangles_center[:, 2] < 0.03)
    path = tmp_path / "open.stl"
    s.export(path)
    with pytest.raises(MeshError) as e:
        repair_mesh(load_mesh(path), where=path)
    msg = str(e.value)
    assert "not watertight after repair" in msg and str(path) in msg and "\n" not in msg


def test_empty_mesh_refused(tmp_path):
    path = tmp_path / "empty.obj"
    path.write_text("# nothing here\n")
    with pytest.raises(MeshError, match=r"empty.obj: mesh is empty \(no faces\); export"):
        load_mesh(path)
    with pytest.raises(MeshError, match="mesh is empty"):
        repair_mesh(trimesh.Trimesh())


def test_flat_mesh_refused():
    flat = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2], [0, 2, 1]], process=False)
    with pytest.raises(MeshError):
        repair_mesh(flat)


def test_missing_and_unsupported_mesh_files(tmp_path):
    with pytest.raises(MeshError, match="object mesh not found"):
        load_mesh(tmp_path / "nope.stl")
    (tmp_path / "x.fbx").write_text("x")
    with pytest.raises(MeshError, match="unsupported mesh format '.fbx'"):
        load_mesh(tmp_path / "x.fbx")


@pytest.mark.slow
def test_decomposition_deterministic():
    t = build_primitive(ObjectSpec(name="t", shape="torus", params=PRIMITIVES["torus"][0]))
    a = decompose(t, 0.1, seed=0)
    b = decompose(t, 0.1, seed=0)
    assert len(a) == len(b) > 1
    assert all(np.allclose(x.vertices, y.vertices) for x, y in zip(a, b))


def test_mesh_file_object(tmp_path):
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=40.0)  # millimetres
    mesh.export(tmp_path / "ball.stl")
    spec = ObjectSpec(name="ball", shape="mesh", params={"file": str(tmp_path / "ball.stl"), "scale": 0.001})
    info = build_object(spec, tmp_path / "o")
    assert info["exact_volume"] == pytest.approx(mesh.volume * 1e-9, rel=1e-6)
