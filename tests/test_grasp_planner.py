"""The grasp planner on the embedded hand: closing, determinism, grasp files, resume and skips."""
from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from grasp_planner.autograsp import CloseParams, close_fingers, finger_chains
from grasp_planner.contact_zones import zones_from_share
from grasp_planner.eigengrasp import EigengraspBasis
from grasp_planner.grasp_file import GraspFileError, check_compatible, grasp_path, read_grasp_file
from grasp_planner.object_field import ObjectField
from grasp_planner.physics import penetration_depth
from grasp_planner.planner import PlannerParams, plan_object
from grasp_planner.rigid_hand import RigidHand
from grasp_planner.run import plan_manifest
from obman_gen.objects.manifest import build_object_manifest
from obman_gen.objects.procedural import generate
from obman_gen.seeding import derive_rng

pytestmark = pytest.mark.slow


def small_params(**kw) -> PlannerParams:
    p = PlannerParams(simulate=False, **kw)
    p.anneal.n_chains, p.anneal.n_steps, p.anneal.best_list = 8, 60, 8
    return p


def test_rigid_parts_follow_lbs(hand_model):
    """Posing the rigid parts matches LBS on vertices whose skinning is (nearly) rigid."""
    hand = RigidHand.from_model(hand_model)
    rng = np.random.default_rng(0)
    pose = hand_model.pca_to_pose(rng.normal(scale=0.3, size=(2, 3)), rng.normal(size=(2, 6)))
    trans = rng.normal(scale=0.05, size=(2, 3))
    from grasp_planner.rigid_hand import local_rotations

    R, P = hand.forward_kinematics(pose[:, :3], trans, local_rotations(hand_model, pose[:, 3:]))
    rigid = hand.pose_vertices(R, P)
    lbs = hand_model.forward(pose=pose, trans=trans).verts
    solid = hand_model.weights.max(1) > 1 - 1e-9
    assert solid.sum() > 100
    np.testing.assert_allclose(rigid[:, solid], lbs[:, solid], atol=1e-9)


def test_part_hull_inside_counts_with_and_without_the_tree(hand_model):
    """The KD-tree path of points_inside_parts (one ball query for every posed part) counts the
    same points as the dense one, for posed hands around and inside a point cloud; and the counts
    are those of an independent half-space test against each part's hull."""
    from scipy.spatial import Delaunay, cKDTree

    from grasp_planner.rigid_hand import N_PARTS, local_rotations

    hand = RigidHand.from_model(hand_model)
    rng = np.random.default_rng(4)
    pose = hand_model.pca_to_pose(rng.normal(scale=0.3, size=(6, 3)), rng.normal(size=(6, 6)))
    R, P = hand.forward_kinematics(pose[:, :3], rng.normal(scale=0.01, size=(6, 3)),
                                   local_rotations(hand_model, pose[:, 3:]))
    pts = hand.pose_vertices(R[:1], P[:1])[0].mean(0) + rng.normal(scale=0.04, size=(4000, 3))
    dense = hand.points_inside_parts(R, P, pts)
    tree = hand.points_inside_parts(R, P, pts, tree=cKDTree(pts))
    np.testing.assert_array_equal(tree, dense)
    assert dense.sum() > 100 and (dense > 0).sum() > 20  # many parts of many hands hold points
    some = [0, 3, 15]
    np.testing.assert_array_equal(hand.points_inside_parts(R, P, pts, parts=some, tree=cKDTree(pts))[:, some],
                                  dense[:, some])
    for b in range(2):  # the posed hull's own triangulation decides, for a few parts
        for j in (0, 6, 15):
            local = hand.hulls[j].verts - hand.rest_joints[j]
            posed = local @ R[b, j].T + P[b, j]
            assert (Delaunay(posed).find_simplex(pts) >= 0).sum() == dense[b, j]
    assert dense.shape == (6, N_PARTS)


def test_virtual_contacts_are_on_the_palm_side(hand_model):
    hand = RigidHand.from_model(hand_model)
    n = trimesh.Trimesh(hand.rest_verts, hand_model.faces, process=False).vertex_normals[hand.virtual_contacts]
    facing = np.einsum("ij,ij->i", n, hand.pad_dirs[hand.vc_part])
    assert len(hand.virtual_contacts) >= 16 and (facing > 0.3).all()


def test_closing_stops_at_contact(hand_model):
    """Fingers close onto a slab under the palm and stop on its surface, not inside it."""
    hand = RigidHand.from_model(hand_model)
    basis = EigengraspBasis.from_model(hand_model)
    v = hand.rest_verts
    # Hand lies flat, palm facing -y; a slab whose top sits 1.5 cm below the palm, under the fingers.
    top = v[:, 1].min() - 0.015
    slab = trimesh.creation.box(extents=[0.3, 0.04, 0.3])
    slab.apply_translation([v[:, 0].mean() - 0.05, top - 0.02, v[:, 2].mean()])
    fld = ObjectField.build(slab)
    params = CloseParams()
    pose, flex, dmin = close_fingers(hand, fld, basis, np.zeros((1, 3)), np.zeros((1, 3)), None, params,
                                     finger_pose=np.zeros((1, 45)))
    assert (dmin >= -params.pen_tol - 1e-4).all(), "a part went into the slab"
    for chain in finger_chains(hand):
        tip = chain[-1]
        assert flex[0, np.asarray(chain) - 1].sum() > 0.2, "finger did not close"
        # Each finger ends on the slab: some part of it within the touch tolerance.
        assert dmin[0, chain].min() < params.touch_tol + 1e-4, f"finger {hand_model.joint_names[tip]} stopped short"


def test_plan_is_deterministic_and_touches(hand_model):
    mesh = generate("can", derive_rng(0, "objects", "test-can"))
    a, sa = plan_object(hand_model, mesh, derive_rng(5, "grasps", "can"), small_params())
    # Another seed planned in between: state left behind by a plan (caches, RNGs) must not change the next.
    other = plan_object(hand_model, mesh, derive_rng(6, "grasps", "can"), small_params())[0]
    b, sb = plan_object(hand_model, mesh, derive_rng(5, "grasps", "can"), small_params())
    assert len(a) >= 1 and len(a) == len(b)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.mano_pose, y.mano_pose)
        np.testing.assert_array_equal(x.trans, y.trans)
        assert x.epsilon == y.epsilon > 0
    # The stored MANO pose reproduces a hand that touches the object and barely penetrates it.
    g = a[0]
    verts = hand_model.forward(pose=g.mano_pose[None], trans=g.trans[None]).verts[0]
    dist = np.abs(trimesh.proximity.signed_distance(mesh, verts))
    assert dist.min() < 0.003
    assert penetration_depth(verts, hand_model.faces, mesh.vertices, mesh.faces) <= 0.002
    assert not other or not np.array_equal(other[0].mano_pose, g.mano_pose)  # another seed, another result


def test_plan_manifest_resumes_and_records_broken_objects(tmp_path, hand_model):
    man = tmp_path / "manifests"
    build_object_manifest(out_dir=man, mesh_dir=tmp_path / "meshes", base_seed=0, per_category=1,
                          categories=("can", "bottle", "bowl"), verbose=False)
    lib_lines = [json.loads(x) for x in (man / "objects.jsonl").read_text().splitlines()[1:]]
    broken = next(r for r in lib_lines if r["category"] == "bowl")
    (tmp_path / "meshes" / broken["mesh"]).write_text("v 0 0 0\nf 1 1 1\n")  # corrupt after the manifest
    gdir = man / "grasps"
    s1 = plan_manifest(man / "objects.jsonl", gdir, base_seed=0, params=small_params())
    assert s1.objects == 3 and s1.failed == 1 and s1.planned == 2
    failed = [json.loads(x) for x in (gdir / "failed.jsonl").read_text().splitlines()]
    assert failed[0]["object_id"] == broken["id"]
    doc = read_grasp_file(grasp_path(gdir, lib_lines[0]["id"]))
    for key in ("object_id", "object_cat", "object_scale", "hand", "object_mesh", "grasps", "seed"):
        assert key in doc
    for g in doc["grasps"]:
        assert len(g["mano_pose"]) == 48 and len(g["pca_pose"]) == 45 and g["epsilon"] > 0
        assert g["penetration_mm"] <= 2.0
    mtime = grasp_path(gdir, lib_lines[0]["id"]).stat().st_mtime_ns
    s2 = plan_manifest(man / "objects.jsonl", gdir, base_seed=0, params=small_params())
    assert s2.resumed == 2 and s2.planned == 0 and s2.failed == 1
    assert grasp_path(gdir, lib_lines[0]["id"]).stat().st_mtime_ns == mtime  # not redone


def test_grasps_refused_for_another_hand_or_mesh(tmp_path, hand_model, left_hand_model):
    doc = {"hand": {"sha256": hand_model.sha256, "side": "right", "source": "embedded", "file": "x"},
           "object_mesh": {"sha256": "abc"}, "object_id": "o"}
    check_compatible(doc, hand_model, "abc")
    with pytest.raises(GraspFileError, match="re-plan"):
        check_compatible(doc, left_hand_model, "abc")
    with pytest.raises(GraspFileError, match="another mesh"):
        check_compatible(doc, hand_model, "def")
    with pytest.raises(GraspFileError, match="not found"):
        read_grasp_file(tmp_path / "missing.json")


def test_contact_zones_are_connected_regions(hand_model):
    share = np.zeros(hand_model.n_verts)
    tips = [hand_model.tip_vertex_ids[f] for f in ("thumb", "index", "middle")]
    import scipy.sparse

    f = hand_model.faces
    adj = scipy.sparse.coo_matrix((np.ones(f.size), (f.ravel(), np.roll(f, 1, axis=1).ravel())),
                                  shape=(hand_model.n_verts,) * 2).tocsr()
    for t in tips:
        ring = np.unique(np.r_[t, adj[t].indices])
        share[ring] = 0.5
    zones = zones_from_share(hand_model, share, threshold=0.08)
    assert len(zones) == 3
    assert sorted(int(np.isin(tips, z).sum()) for z in zones) == [1, 1, 1]


def test_left_hand_plans_mirror_image_grasps(left_hand_model):
    """The left model (mirrored) plans force-closure grasps with its palm on the object."""
    mesh = generate("can", derive_rng(0, "objects", "test-can"))
    kept, _ = plan_object(left_hand_model, mesh, derive_rng(5, "grasps", "can"), small_params())
    assert kept and kept[0].epsilon > 0
    verts = left_hand_model.forward(pose=kept[0].mano_pose[None], trans=kept[0].trans[None]).verts[0]
    assert np.abs(trimesh.proximity.signed_distance(mesh, verts)).min() < 0.003


def test_rebuilt_hand_with_rounding_noise_is_accepted_but_another_geometry_is_not(hand_model):
    """The embedded hand rebuilt elsewhere differs in its last bits (new sha256): its grasps still
    apply. A hand whose geometry really differs (0.1 mm) is refused."""
    import dataclasses

    from grasp_planner.grasp_file import hand_record

    doc = {"hand": hand_record(hand_model), "object_mesh": {"sha256": "abc"}, "object_id": "o"}
    rng = np.random.default_rng(0)
    noisy = dataclasses.replace(hand_model, sha256="0" * 64,
                                v_template=hand_model.v_template + 1e-13 * rng.standard_normal(hand_model.v_template.shape),
                                J_regressor=hand_model.J_regressor * (1 + 1e-7 * rng.standard_normal(hand_model.J_regressor.shape)))
    check_compatible(doc, noisy, "abc")
    other = dataclasses.replace(hand_model, sha256="1" * 64, v_template=hand_model.v_template * 1.001)
    with pytest.raises(GraspFileError, match="re-plan"):
        check_compatible(doc, other, "abc")
    legacy = {**doc, "hand": {k: v for k, v in doc["hand"].items() if k != "signature"}}
    with pytest.raises(GraspFileError, match="re-plan"):  # no signature: bytes must match
        check_compatible(legacy, noisy, "abc")


@pytest.mark.slow  # two default searches
def test_search_rates_potential_quality_lazily_without_changing_what_it_finds(hand_model, monkeypatch):
    """The search rates a proposal's potential quality only when its energy is used; a search
    that rates every proposal first (quality folded into the energy) ends in the same best list,
    and the quality term's rows carry every hand with a positive epsilon."""
    import grasp_planner.annealing as annealing
    from grasp_planner.annealing import anneal, pose_hand
    from grasp_planner.energy import EnergyParams, EnergyTerms, QualityTerm, contact_energy, contact_energy_terms
    from grasp_planner.quality import friction_cone_wrenches, wrench_space_quality

    mesh = generate("can", derive_rng(0, "objects", "test-can"))
    hand, basis = RigidHand.from_model(hand_model), EigengraspBasis.from_model(hand_model)
    fld = ObjectField.build(mesh)
    p = PlannerParams().anneal  # the default search: a short one rates few proposals late
    counts = {"rows": 0, "rated": 0}

    def counted(hand, field, R, P, params):
        terms = contact_energy_terms(hand, field, R, P, params)
        counts["rows"] += len(terms.quality.rows)
        return terms

    rate = QualityTerm.bonus

    def bonus(self, which):
        counts["rated"] += len(which)
        return rate(self, which)

    with monkeypatch.context() as m:
        m.setattr(annealing, "contact_energy_terms", counted)
        m.setattr(QualityTerm, "bonus", bonus)
        lazy, e_lazy = anneal(hand, fld, basis, derive_rng(3, "search"), p)
    assert 0 < counts["rated"] < counts["rows"], counts  # some proposals' quality was never needed

    def eager(hand, field, R, P, params):
        t = contact_energy_terms(hand, field, R, P, params)
        t.contact[t.quality.rows] -= t.quality.bonus(t.quality.rows)
        none = np.zeros(0, np.int64)
        q = t.quality
        return EnergyTerms(t.contact, t.n_close, t.deepest, QualityTerm(none, q.wrenches, none, none, q.m, q.w_quality))

    with monkeypatch.context() as m:
        m.setattr(annealing, "contact_energy_terms", eager)
        ref, e_ref = anneal(hand, fld, basis, derive_rng(3, "search"), p)
    np.testing.assert_array_equal(e_lazy, e_ref)
    np.testing.assert_array_equal(lazy.rotvec, ref.rotvec)
    np.testing.assert_array_equal(lazy.amp, ref.amp)

    # The energy by its definition (every hand with min_close close contacts rated) on the best list.
    ep = EnergyParams()
    R, P = pose_hand(hand, basis, lazy)
    e, n_close = contact_energy(hand, fld, R, P, ep)
    pts = hand.pose_vertices(R, P, hand.virtual_contacts)
    pads = np.einsum("bcij,cj->bci", R[:, hand.vc_part], hand.pad_dirs[hand.vc_part])
    sd, q, n = fld.query(pts)
    align = 1.0 + np.einsum("bci,bci->bc", pads, n)
    ref_e = (np.abs(sd) / ep.d0 + ep.w_align * align).mean(axis=1)
    rated = 0
    for b in np.flatnonzero(n_close >= ep.min_close):
        idx = np.flatnonzero((np.abs(sd[b]) < ep.close_dist) & (align[b] < 0.7))
        idx = idx[np.argsort(np.abs(sd[b, idx]))[: ep.max_quality_contacts]]
        w = friction_cone_wrenches(q[b, idx], n[b, idx], fld.center_mass, fld.max_radius, ep.mu, ep.n_edges_search)
        eps, _ = wrench_space_quality(w)
        if eps > 0:
            ref_e[b] -= ep.w_quality * eps
            rated += 1
    assert rated > 0, "no hand of the best list had a positive potential quality: the test proves nothing"
    np.testing.assert_allclose(e, ref_e, rtol=0, atol=1e-12)


def test_closing_measures_only_moved_parts_with_the_same_result(hand_model, monkeypatch):
    """Closing re-measures only the parts whose joints moved; measuring every part of every hand
    at every step instead closes the same hands to the same flexion and distances."""
    import grasp_planner.autograsp as autograsp
    from grasp_planner.annealing import initial_states
    from grasp_planner.autograsp import part_distances

    mesh = generate("mug", derive_rng(0, "objects", "test-mug"))
    hand, basis = RigidHand.from_model(hand_model), EigengraspBasis.from_model(hand_model)
    fld = ObjectField.build(mesh)
    s = initial_states(hand, fld, basis, derive_rng(2, "starts"), 12, PlannerParams().anneal)
    points = []
    measure = fld.signed_distance

    def counted(v, below=None):
        points.append(v.size // 3)
        return measure(v, below)

    monkeypatch.setattr(fld, "signed_distance", counted)

    class EveryPart:
        def __init__(self, hand, fld, rotvec, trans, pose):
            self.args = hand, fld, rotvec, trans, pose

        def __call__(self, f, rows, inside=True):
            hand, fld, rotvec, trans, pose = self.args
            R, P = hand.forward_kinematics(rotvec[rows], trans[rows],
                                           autograsp.local_rotations(hand.model, pose[rows], f))
            return part_distances(hand, fld, R, P, inside)

    a = autograsp.close_fingers(hand, fld, basis, s.rotvec, s.trans, s.amp)
    n_cached, points[:] = sum(points), []
    with monkeypatch.context() as m:
        m.setattr(autograsp, "_PartMeasures", EveryPart)
        b = autograsp.close_fingers(hand, fld, basis, s.rotvec, s.trans, s.amp)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    assert (a[1] > 0).any(), "no finger closed: the test proves nothing"
    assert n_cached < 0.7 * sum(points), (n_cached, sum(points))  # the unmoved parts were not measured again


def test_a_hand_whose_virtual_contact_is_deep_collides(hand_model):
    """The search rejects a proposal whose virtual contact is deeper than the collision tolerance
    without the collision test: every such hand is one the test calls colliding."""
    from grasp_planner.annealing import initial_states, pose_hand
    from grasp_planner.energy import COLLISION_TOL, EnergyParams, collides, contact_energy_terms

    mesh = generate("bottle", derive_rng(0, "objects", "test-bottle"))
    hand, basis = RigidHand.from_model(hand_model), EigengraspBasis.from_model(hand_model)
    fld = ObjectField.build(mesh)
    s = initial_states(hand, fld, basis, derive_rng(4, "starts"), 40, PlannerParams().anneal)
    # Push the hands toward the object's centre by 0-4 cm: from hovering to well inside.
    toward = fld.center_mass - (s.trans + hand.rest_joints[0])
    toward /= np.linalg.norm(toward, axis=1, keepdims=True)
    s.trans += toward * np.linspace(0.0, 0.04, len(s))[:, None]
    R, P = pose_hand(hand, basis, s)
    deep = contact_energy_terms(hand, fld, R, P, EnergyParams()).deepest < -COLLISION_TOL
    hit = collides(hand, fld, R, P)
    assert deep.any() and (~deep).any() and (hit & ~deep).any(), (deep.sum(), hit.sum())
    assert hit[deep].all()


def test_nearest_sample_queries_match_scipy(hand_model):
    """The field's nearest-sample queries (pykdtree) find the neighbours and distances scipy's
    cKDTree finds, near the surface and far from it, with and without an upper bound."""
    from scipy.spatial import cKDTree

    fld = ObjectField.build(generate("mug", derive_rng(0, "objects", "test-mug")))
    rng = np.random.default_rng(0)
    pick = rng.choice(len(fld.samples), 3000)
    pts = fld.samples[pick] + fld.normals[pick] * rng.uniform(-0.01, 0.08, (3000, 1)) + rng.normal(0, 1e-3, (3000, 3))
    ref = cKDTree(fld.samples)
    for bound in (None, 0.012):
        d, i = fld.nearest(pts, upper_bound=bound)
        rd, ri = ref.query(pts, distance_upper_bound=np.inf if bound is None else bound)
        found = np.isfinite(rd)
        assert found.any() and (bound is None or (~found).any())
        np.testing.assert_array_equal(np.isfinite(d), found)
        np.testing.assert_array_equal(np.asarray(i)[found], ri[found])
        np.testing.assert_allclose(d[found], rd[found], rtol=0, atol=1e-15)
        assert (np.asarray(i)[~found] == len(fld.samples)).all()  # a miss: an index past the end


def test_nearest_sample_tree_is_loaded_before_the_planner_limits_threads():
    """pykdtree's OpenMP runtime is loaded when the planner is imported, so the one-thread limit a
    planner worker sets (threadpoolctl, which limits only loaded runtimes) holds for its first object."""
    import subprocess
    import sys

    code = ("import grasp_planner.run; from threadpoolctl import threadpool_info; "
            "print(any(p['internal_api'] == 'openmp' and 'pykdtree' in p['filepath'] for p in threadpool_info()))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "True", out.stdout + out.stderr


def test_no_grasp_reason_counts_what_rejected_the_candidates(hand_model):
    from grasp_planner.object_mesh import no_grasp_reason

    mesh = generate("can", derive_rng(0, "objects", "test-can"))
    _, stats = plan_object(hand_model, mesh, derive_rng(5, "grasps", "can"), small_params())
    # Squeezed hands are not rated: force closure is counted among the others.
    assert stats["n_force_closure"] + stats["n_squeezed"] <= stats["n_executions"]
    reason = no_grasp_reason(mesh, 0.142, {"n_executions": 32, "n_force_closure": 0, "n_squeezed": 30})
    assert "0 of 32 executions force-closure, 30 squeezed" in reason and "try more search" in reason
