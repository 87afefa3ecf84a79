"""What the planner keeps: force-closure grasps ranked by G = γ_palm·√N_p·‖[ε, v]‖, near-duplicates
dropped, penetrating grasps rejected, at most ``keep``; and a real planned grasp file whose
``quality`` is that score of its own fields (plus the pybullet simulation path)."""
from __future__ import annotations

import json

import numpy as np
import pytest

from grasp_planner.grasp_file import grasp_path, read_grasp_file
from grasp_planner.physics import penetration_depth, simulation_displacement
from grasp_planner.planner import GraspCandidate, PlannerParams, select_grasps
from grasp_planner.quality import grasp_score
from grasp_planner.run import plan_manifest
from obman_gen.objects.manifest import build_object_manifest
from obman_gen.objects.procedural import generate
from obman_gen.seeding import derive_rng


@pytest.fixture(scope="module")
def can():
    return generate("can", derive_rng(0, "objects", "test-can"))


def _cand(name: str, score: float, trans, rotvec=(0.0, 0.0, 0.0), epsilon: float = 0.1,
          squeezed: bool = False) -> GraspCandidate:
    return GraspCandidate(rotvec=np.asarray(rotvec, float), trans=np.asarray(trans, float),
                          finger_pose=np.zeros(45), execution=name, energy=0.0, epsilon=epsilon,
                          volume=0.01, parts_in_contact=[0, 3], squeezed=squeezed, score=score)


def _centre(hand_model, can) -> np.ndarray:
    """The translation that puts the flat hand's vertex centroid at the can's centre."""
    return can.bounds.mean(0) - hand_model.forward(pose=np.zeros((1, 48))).verts[0].mean(0)


def _pool(hand_model, can) -> list[GraspCandidate]:
    """Hands far from the can (no penetration) except 'inside', which sits in it; 'dup_b' is 'b'
    moved 1 cm (a near-duplicate), 'turned' is 'a''s position turned by 1 rad (distinct)."""
    centre = _centre(hand_model, can)
    far = centre + np.array([0.6, 0.0, 0.0])
    return [
        _cand("a", 1.0, far),
        _cand("b", 3.0, far + [0.2, 0, 0]),
        _cand("c", 2.0, far + [0.4, 0, 0]),
        _cand("inside", 5.0, centre),
        _cand("dup_b", 2.5, far + [0.2, 0.01, 0]),
        _cand("turned", 0.5, far, rotvec=(0.0, 1.0, 0.0)),
        _cand("no_closure", 10.0, far + [0.6, 0, 0], epsilon=-1.0),
        _cand("squeezed", 9.0, far + [0.8, 0, 0], squeezed=True),
    ]


def test_selection_ranks_filters_dedups_and_cuts(hand_model, can):
    params = PlannerParams(simulate=False, keep=10)
    pool = _pool(hand_model, can)
    verts = hand_model.forward(pose=pool[3].mano_pose[None], trans=pool[3].trans[None]).verts[0]
    assert penetration_depth(verts, hand_model.faces, can.vertices, can.faces) > 5 * params.max_penetration
    kept, rejected = select_grasps(pool, hand_model, can, params)
    # Best score first; 'inside' rejected for penetration, 'dup_b' dropped, no closure/squeezed excluded.
    assert [c.execution for c in kept] == ["b", "c", "a", "turned"]
    assert rejected == {"penetration": 1, "simulation": 0}
    assert all(c.penetration <= params.max_penetration for c in kept)
    # The top-keep cut.
    kept2, _ = select_grasps(_pool(hand_model, can), hand_model, can, PlannerParams(simulate=False, keep=2))
    assert [c.execution for c in kept2] == ["b", "c"]
    # A looser penetration limit keeps the penetrating grasp, first (it scores highest).
    loose = PlannerParams(simulate=False, keep=10, max_penetration=1.0)
    assert [c.execution for c in select_grasps(_pool(hand_model, can), hand_model, can, loose)[0]][0] == "inside"


def test_near_duplicates_need_both_close_rotation_and_position(hand_model, can):
    """A candidate is a duplicate of a kept one only within distinct_rot radians *and* 2 cm."""
    centre = _centre(hand_model, can) + [0.6, 0, 0]
    pool = [_cand("k", 2.0, centre), _cand("near", 1.9, centre + [0, 0, 0.019], rotvec=(0, 0.49, 0)),
            _cand("moved", 1.8, centre + [0, 0, 0.021]), _cand("rot", 1.7, centre, rotvec=(0.51, 0, 0))]
    kept, _ = select_grasps(pool, hand_model, can, PlannerParams(simulate=False, keep=10))
    assert [c.execution for c in kept] == ["k", "moved", "rot"]


@pytest.mark.slow
def test_planned_grasp_file_is_ranked_scored_and_simulated(tmp_path, hand_model):
    """One real planning run with simulate=True: the written file's quality is the score of its own
    epsilon, volume, palm contact and part count; grasps best first, at most keep, distinct, not
    penetrating; the recorded penetration and simulation displacement are those of its pose."""
    man = tmp_path / "manifests"
    build_object_manifest(out_dir=man, mesh_dir=tmp_path / "meshes", base_seed=0, per_category=1,
                          categories=("can",), split_fractions=(1.0, 0.0, 0.0), verbose=False)
    p = PlannerParams(simulate=True, keep=2)
    p.anneal.n_chains, p.anneal.n_steps, p.anneal.best_list = 8, 60, 8
    oid = json.loads((man / "objects.jsonl").read_text().splitlines()[1])["id"]
    s = plan_manifest(man / "objects.jsonl", man / "grasps", 0, ids=[oid], params=p)
    assert s.planned == 1 and s.failed == 0
    doc = read_grasp_file(grasp_path(man / "grasps", oid))
    gs = doc["grasps"]
    assert 1 <= len(gs) <= p.keep
    q = [g["quality"] for g in gs]
    for g in gs:
        want = grasp_score(g["epsilon"], g["volume"], g["palm_contact"], g["n_phalanges"])
        assert g["quality"] == pytest.approx(want, rel=1e-12)
        assert g["palm_contact"] == (hand_model.joint_names[0] in g["links_in_contact"])  # part 0: the palm
        assert g["n_phalanges"] == len(g["links_in_contact"]) and g["epsilon"] > 0
    assert q == sorted(q, reverse=True)
    from obman_gen.objects.library import ObjectLibrary

    mesh = ObjectLibrary(man / "objects.jsonl").load(oid)
    free_fall = 9.81 * (1 / 240) ** 2 * 35 * 36 / 2  # what the simulation's 35 steps let an object fall
    for g in gs:
        verts = hand_model.forward(pose=np.asarray(g["mano_pose"])[None], trans=np.asarray(g["mano_trans"])[None]).verts[0]
        pen = penetration_depth(verts, hand_model.faces, mesh.vertices, mesh.faces)
        assert pen <= p.max_penetration and g["penetration_mm"] == pytest.approx(1e3 * pen, abs=1e-6)
        assert g["sim_displacement_mm"] is not None and 0 <= g["sim_displacement_mm"] <= 1e3 * free_fall * 1.01
        d = simulation_displacement(verts, hand_model.faces, mesh.vertices, mesh.faces, gravity=p.gravity,
                                    vhacd_cache_dir=str(tmp_path / "vhacd"))
        assert g["sim_displacement_mm"] == pytest.approx(1e3 * d, abs=1e-3)
    if len(gs) == 2:  # distinct: far apart in rotation or position
        from scipy.spatial.transform import Rotation as R

        a, b = (np.asarray(g["mano_pose"][:3]) for g in gs)
        ta, tb = (np.asarray(g["mano_trans"]) for g in gs)
        assert (R.from_rotvec(a).inv() * R.from_rotvec(b)).magnitude() >= p.distinct_rot or np.linalg.norm(ta - tb) >= 0.02
