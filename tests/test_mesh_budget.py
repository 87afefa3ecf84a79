"""Meshes above the face budget are simplified before repair, keeping their shape: a scan with
millions of faces must not cost minutes and gigabytes in every later stage."""
from __future__ import annotations

import numpy as np
import trimesh

from obman_gen.objects.validate import MAX_EXTENT_CHANGE, MAX_INPUT_FACES, repair_mesh


def test_a_mesh_over_the_budget_is_simplified_and_keeps_its_shape():
    mesh = trimesh.creation.icosphere(subdivisions=7, radius=0.04)  # 327,680 faces
    mesh.apply_scale([1.0, 1.5, 0.8])
    assert len(mesh.faces) > MAX_INPUT_FACES
    out, rep = repair_mesh(mesh)
    assert rep.ok and len(out.faces) <= MAX_INPUT_FACES
    assert any("simplified 327680 ->" in s for s in rep.steps)
    assert out.is_watertight and out.volume > 0
    np.testing.assert_allclose(out.extents, mesh.extents, rtol=MAX_EXTENT_CHANGE)
    assert abs(out.volume - mesh.volume) / mesh.volume < 0.01


def test_a_mesh_within_the_budget_keeps_its_faces():
    mesh = trimesh.creation.icosphere(subdivisions=4, radius=0.04)
    out, rep = repair_mesh(mesh, max_input_faces=len(mesh.faces))
    assert rep.ok and len(out.faces) == len(mesh.faces)
    assert not any("simplified" in s for s in rep.steps)
