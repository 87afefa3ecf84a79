"""``verify`` on sequence datasets (issue 27): the temporal checks of one clip, on metas built here from a
world state (a hand, an object and fixed cameras over T frames), each tolerance from both sides with
the boundary values written out; the index mapping; verify_dataset's clip-by-clip streaming and
check_every; and, on a fabricated sequence dataset, a clean run and each planted fault reported."""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field

import numpy as np
import pytest

from obman_gen.atomic import write_pickle
from obman_gen.dataset import verify as verify_mod
from obman_gen.dataset.sequence_index import clip_indices, clip_of, index_of
from obman_gen.dataset.verify import check_sequence, sequence_settings, verify_dataset

CLIP = 1  # not clip 0: the index offset of a clip is part of what is checked
PHASES = ["approach", "approach", "approach", "close", "close", "lift", "lift", "hold"]


# ---------------------------------------------------------------------- the index mapping
def test_index_mapping_is_camera_major_and_invertible():
    # i = (c*K + k)*T + t, written out for T = 3 frames, K = 2 cameras.
    assert [clip_of(i, 3, 2) for i in range(7)] == [(0, 0, 0), (0, 0, 1), (0, 0, 2), (0, 1, 0), (0, 1, 1),
                                                    (0, 1, 2), (1, 0, 0)]
    assert index_of(1, 1, 2, 3, 2) == 11 and clip_indices(1, 3, 2) == range(6, 12)
    for i in range(60):
        assert index_of(*clip_of(i, 5, 3), 5, 3) == i
        assert i in clip_indices(clip_of(i, 5, 3)[0], 5, 3)
    with pytest.raises(ValueError):
        index_of(0, 2, 0, 3, 2)  # no camera 2 of 2
    with pytest.raises(ValueError):
        index_of(0, 0, 3, 3, 2)  # no frame 3 of 3
    with pytest.raises(ValueError):
        clip_of(0, 0, 1)


# ---------------------------------------------------------------------- a clip built from a world state
def _pose(R: np.ndarray, t) -> np.ndarray:
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = R, t
    return M


def _rot_z(deg: float) -> np.ndarray:
    a = math.radians(deg)
    return np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1.0]])


def _look_at(eye, target=(0.0, 0.0, 0.05)) -> np.ndarray:
    """world -> Blender camera (looking down -z, y up) of a camera at ``eye`` looking at ``target``."""
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    z = (eye - target) / np.linalg.norm(eye - target)
    x = np.cross([0.0, 0.0, 1.0], z)
    x /= np.linalg.norm(x)
    R = np.stack([x, np.cross(z, x), z])  # rows: the camera's axes in the world
    return _pose(R, -R @ eye)


@dataclass
class World:
    """T frames of a clip in its world (metres, z up) and K cameras' world_to_cam per frame."""
    fps: float = 30.0
    T: int = 8
    K: int = 2
    s: float = 0.2
    hand: np.ndarray = field(default=None)  # (T, V, 3)
    obj: np.ndarray = field(default=None)  # (T, 4, 4)
    cams: np.ndarray = field(default=None)  # (K, T, 4, 4)
    phases: list = field(default_factory=lambda: list(PHASES))
    clip: dict = field(default_factory=lambda: {
        "grasp_index": 3, "object_id": "02876657/box000", "lift": True, "lift_height_m": 0.02,
        "lift_displacement_mm": float("nan"), "max_penetration_mm": 1.5, "approach_distance_m": 0.06,
        "camera_path": "static"})

    def __post_init__(self):
        rng = np.random.default_rng(0)
        cloud = rng.uniform(-0.03, 0.03, (30, 3))
        # The hand approaches at 2 cm a frame (0.6 m/s at 30 fps), closes, then lifts with the object
        # at 1 cm a frame; the object rests until the lift.
        centre = [np.array([0.14 - 0.02 * min(t, 3), 0.0, 0.05]) for t in range(self.T)]
        lift = [0.01 * max(0, t - 4) for t in range(self.T)]
        self.hand = np.stack([cloud + c + [0, 0, z] for c, z in zip(centre, lift)])
        self.obj = np.stack([_pose(_rot_z(30), [0.0, 0.0, z]) for z in lift])
        eyes = [(0.6 * math.cos(a), 0.6 * math.sin(a), 0.3) for a in np.radians(np.arange(self.K) * 120.0)]
        self.cams = np.stack([np.stack([_look_at(e)] * self.T) for e in eyes])

    def metas(self) -> dict[int, dict]:
        """The clip's frames as a renderer writes them (float32 arrays)."""
        out = {}
        S = np.diag([self.s, self.s, self.s, 1.0])
        for k in range(self.K):
            for t in range(self.T):
                W = self.cams[k, t]
                out[index_of(CLIP, k, t, self.T, self.K)] = {
                    "sequence_id": CLIP, "frame_index": t, "camera_index": k, "num_frames": self.T,
                    "num_cameras": self.K, "fps": self.fps, "phase": self.phases[t], "clip": copy.deepcopy(self.clip),
                    "world_to_cam": W.astype(np.float32), "obj_to_world": self.obj[t].astype(np.float32),
                    "affine_transform": (W @ self.obj[t] @ S).astype(np.float32), "obj_scale": self.s,
                    "verts_3d": (self.hand[t] @ W[:3, :3].T + W[:3, 3]).astype(np.float32)}
        return out


def _check(world: World, metas: dict | None = None) -> list[str]:
    return check_sequence(world.metas() if metas is None else metas, CLIP, world.T, world.K, world.fps, "train")


def _idx(world: World, k: int, t: int) -> int:
    return index_of(CLIP, k, t, world.T, world.K)


def _moved(M: np.ndarray, d) -> np.ndarray:
    """``M`` (a world -> camera map) for the camera moved by ``d`` in the world."""
    return M @ _pose(np.eye(3), -np.asarray(d, float))


def test_a_consistent_clip_is_clean():
    assert _check(World()) == []
    assert _check(World(K=3, T=5, fps=10.0, phases=PHASES[:5])) == []


def test_index_keys_and_missing_frames_are_named():
    w = World()
    m = w.metas()
    del m[_idx(w, 1, 4)]
    m[_idx(w, 0, 2)]["frame_index"] = 3
    m[_idx(w, 0, 5)]["num_cameras"] = 3
    m[_idx(w, 1, 6)]["fps"] = 25.0
    probs = _check(w, m)
    assert len(probs) == 4, probs
    i = _idx(w, 1, 4)
    assert i == 28  # (1*2 + 1)*8 + 4
    assert any(p.startswith("train/00000028:") and "frame 4 of camera 1 of clip 1 missing" in p and
               "train/meta/00000028.pkl" in p for p in probs)
    assert any(p.startswith(f"train/{_idx(w, 0, 2):08d} (clip 1, camera 0, frame 2)") and "frame_index 3" in p
               for p in probs)
    assert any(f"{_idx(w, 0, 5):08d}" in p and "num_cameras 3" in p for p in probs)
    assert any(f"{_idx(w, 1, 6):08d}" in p and "fps 25.0" in p for p in probs)


def test_a_static_camera_moved_in_one_frame():
    """1 mm (or 2e-5) reported, 1e-6 (or 8e-6) of float jitter kept: the tolerance is 1e-5."""
    for d, reported in ((1e-3, True), (2e-5, True), (8e-6, False), (1e-6, False)):
        w = World()
        w.cams[1, 5] = _moved(w.cams[1, 5], [d, 0, 0])  # the renderer's files agree with the moved camera
        probs = _check(w)
        assert bool(probs) == reported, (d, probs)
        if reported:
            assert len(probs) == 1 and probs[0].startswith(f"train/{_idx(w, 1, 5):08d}") and \
                "world_to_cam differs from frame 0's" in probs[0] and "static" in probs[0]
    w = World()
    w.cams[0, 3] = w.cams[0, 3] @ _pose(_rot_z(math.degrees(2e-5)), [0, 0, 0])  # turned by 2e-5 rad
    assert len(_check(w)) == 1


def test_only_world_to_cam_changed_breaks_the_projections_too():
    w = World()
    m = w.metas()
    m[_idx(w, 0, 6)]["world_to_cam"] = _moved(w.cams[0, 6], [0, 0.001, 0]).astype(np.float32)
    probs = _check(w, m)
    assert any("affine_transform is not world_to_cam @ obj_to_world" in p for p in probs)
    assert any("the hand in the world" in p and "camera 0's" in p for p in probs)  # camera 1 disagrees with it


def test_the_object_moved_during_the_approach():
    for d, reported in ((1e-3, True), (2e-5, True), (8e-6, False), (1e-6, False)):
        w = World()
        w.obj[2] = _pose(np.eye(3), [0, 0, d]) @ w.obj[2]  # frame 2 of the approach, every camera
        probs = _check(w)
        assert bool(probs) == reported, (d, probs)
        if reported:
            assert len(probs) == w.K and all("moves during the approach" in p for p in probs)
            assert {p.split()[0] for p in probs} == {f"train/{_idx(w, k, 2):08d}" for k in range(w.K)}
    w = World()
    w.obj[3] = _pose(np.eye(3), [0, 0, 1e-3]) @ w.obj[3]  # in the close phase the hand may push it
    assert _check(w) == []


def test_one_camera_sees_another_object_pose_or_hand():
    for d, reported in ((1e-4, True), (2e-5, True), (5e-6, False), (1e-6, False)):
        w = World()
        m = w.metas()
        i = _idx(w, 1, 6)
        m[i]["verts_3d"] = (m[i]["verts_3d"].astype(np.float64) + [0, 0, d]).astype(np.float32)
        probs = _check(w, m)
        assert bool(probs) == reported, (d, probs)
        if reported:
            assert len(probs) == 1 and probs[0].startswith(f"train/{i:08d}") and "the hand in the world" in probs[0]
    w = World()
    m = w.metas()
    i = _idx(w, 1, 7)
    O = _pose(np.eye(3), [0, 0, 1e-4]) @ w.obj[7]
    m[i]["obj_to_world"] = O.astype(np.float32)
    m[i]["affine_transform"] = (w.cams[1, 7] @ O @ np.diag([w.s] * 3 + [1.0])).astype(np.float32)
    probs = _check(w, m)
    assert len(probs) == 1 and "obj_to_world differs from camera 0's" in probs[0], probs


def test_affine_transform_and_rigidity():
    for d, reported in ((1e-4, True), (2e-5, True), (5e-6, False), (1e-6, False)):
        w = World()
        m = w.metas()
        m[_idx(w, 0, 1)]["affine_transform"][0, 3] += d
        assert bool(_check(w, m)) == reported, d
    w = World()
    m = w.metas()
    m[_idx(w, 0, 1)]["obj_scale"] = w.s * 1.001  # the scale is part of the identity
    assert any("affine_transform is not" in p for p in _check(w, m))
    w = World()
    w.obj[6][:3, :3] *= 1.001  # a scaled object pose (affine agrees): not rigid
    probs = _check(w)
    assert any("obj_to_world is not a rigid transform" in p for p in probs) and len(probs) == w.K, probs
    w = World()
    w.obj[6][:3, :3] = w.obj[6][:3, :3] @ np.diag([1.0, 1.0, -1.0])  # a reflection: orthonormal, det -1
    assert any("obj_to_world is not a rigid transform" in p for p in _check(w))


def test_a_hand_jump_is_bounded_by_a_speed():
    """The bound is 5 m/s: at 30 fps a 16 cm step (with the lift's 1 cm up: 4.81 m/s) is kept, 17.5 cm
    (5.26 m/s) reported; at 10 fps the same 17.5 cm step is 1.75 m/s, kept."""
    for fps, step, reported in ((30.0, 0.16, False), (30.0, 0.175, True), (10.0, 0.175, False), (30.0, 0.30, True)):
        w = World(fps=fps)
        w.hand[5:] += [step, 0, 0]  # frames 5.. jump by `step` from frame 4
        probs = _check(w)
        assert bool(probs) == reported, (fps, step, probs)
        if reported:
            assert len(probs) == w.K and all("the hand jumps" in p and "from frame 4" in p for p in probs)
            assert {p.split()[0] for p in probs} == {f"train/{_idx(w, k, 5):08d}" for k in range(w.K)}
    # A jump across a missing frame is measured over the time between the frames present: 17.5 cm over
    # two frames is 2.6 m/s.
    w = World()
    w.hand[5:] += [0.175, 0, 0]
    m = w.metas()
    for k in range(w.K):
        del m[_idx(w, k, 4)]
    assert [p for p in _check(w, m) if "jumps" in p] == []


def test_an_object_jump_is_bounded_by_the_same_speed():
    w = World()
    w.obj[6] = _pose(np.eye(3), [0.175, 0, 0]) @ w.obj[6]  # a lift frame 17.5 cm off: out and back, 5.3 m/s
    probs = _check(w)
    assert len(probs) == 2 * w.K and all("the object jumps" in p for p in probs), probs
    w = World()
    w.obj[6] = _pose(np.eye(3), [0.155, 0, 0]) @ w.obj[6]  # 4.65 m/s (with the lift's 1 cm up: 4.66): kept
    assert _check(w) == []
    # A turn about its centre moves the object's points (|p| <= s/2 = 0.1 m) by up to 2 sin(a/2) * 0.1, on
    # top of the lift's 1 cm: a = 1.85 rad, 16.0 + 1 cm (5.09 m/s) reported; a = 1.7 rad, 15.0 + 1 cm
    # (4.81 m/s) kept.
    w.obj[6] = w.obj[6] @ _pose(_rot_z(math.degrees(1.85)), [0, 0, 0])
    assert any("the object jumps" in p for p in _check(w))
    w = World()
    w.obj[6] = w.obj[6] @ _pose(_rot_z(math.degrees(1.7)), [0, 0, 0])
    assert _check(w) == []


def test_the_clip_dict_is_one_per_clip():
    w = World()
    m = w.metas()
    m[_idx(w, 1, 3)]["clip"]["max_penetration_mm"] = 2.0
    probs = _check(w, m)
    assert len(probs) == 1 and probs[0].startswith(f"train/{_idx(w, 1, 3):08d}") and \
        "clip dict differs" in probs[0] and "max_penetration_mm" in probs[0], probs
    # NaN (no lift displacement measured) equals NaN in every frame: clean above; a lacking key is named once.
    w = World()
    w.clip.pop("camera_path")
    probs = _check(w)
    assert len(probs) == 1 and "clip dict lacks ['camera_path']" in probs[0]


def test_phases_run_in_order_and_agree_across_cameras():
    w = World(phases=["approach", "approach", "close", "approach", "close", "lift", "lift", "hold"])
    probs = _check(w)
    assert len(probs) == w.K and all("phase 'approach' after 'close'" in p for p in probs), probs
    w = World()
    m = w.metas()
    m[_idx(w, 1, 5)]["phase"] = "hold"
    probs = _check(w, m)
    assert any("phase 'hold', camera 0's at this frame is 'lift'" in p for p in probs), probs
    m[_idx(w, 1, 5)]["phase"] = "grasp"
    assert any("phase 'grasp' is none of" in p for p in _check(w, m))


def _orbit(w: World, deg_per_frame: float) -> World:
    w.clip["camera_path"] = "orbit"
    eye = np.array([0.3, 0.0, 0.05])  # 0.3 m from the axis: the centre moves 0.3 * angle a frame
    for k in range(w.K):
        for t in range(w.T):
            w.cams[k, t] = _look_at(_rot_z(k * 120 + t * deg_per_frame) @ eye, (0, 0, 0.05))
    return w


def test_an_orbiting_camera_turns_smoothly():
    """The bounds are per frame, 10 deg and 0.2 m: 9.5 deg a frame kept, 10.5 reported (at 30 and at
    10 fps alike); the static rule does not apply to an orbit."""
    assert _check(_orbit(World(), 9.5)) == []
    for fps in (30.0, 10.0):
        probs = _check(_orbit(World(fps=fps), 10.5))
        assert len(probs) == 2 * (8 - 1) and all("the orbiting camera turns 10.50 deg" in p for p in probs), probs[:2]
    w = _orbit(World(), 1.0)
    w.cams[0, 4] = _look_at(_rot_z(4 + 12.0) @ [0.3, 0, 0.05], (0, 0, 0.05))  # frame 4 jumps 12 deg ahead
    probs = _check(w)
    assert len(probs) == 2 and {p.split()[0] for p in probs} == {f"train/{_idx(w, 0, t):08d}" for t in (4, 5)}
    # The centre: a camera sliding 19 cm a frame kept, 21 cm reported.
    for step, reported in ((0.19, False), (0.21, True)):
        w = World()
        w.clip["camera_path"] = "orbit"
        for t in range(w.T):
            w.cams[1, t] = _moved(w.cams[1, 0], [0, 0, step * t])
        assert bool(_check(w)) == reported, step


def test_a_frame_without_the_sequence_keys_is_named():
    w = World()
    m = w.metas()
    del m[_idx(w, 0, 0)]["obj_to_world"]
    m[_idx(w, 0, 1)]["world_to_cam"] = np.eye(3)
    m[_idx(w, 1, 1)] = None  # unreadable: the per-sample checks name it, not this one
    probs = _check(w, m)
    assert any(p.startswith(f"train/{_idx(w, 0, 0):08d}") and "lacks the sequence keys ['obj_to_world']" in p
               for p in probs)
    assert any(p.startswith(f"train/{_idx(w, 0, 1):08d}") and "not a 4x4 matrix" in p for p in probs)
    assert not any(f"{_idx(w, 1, 1):08d}" in p for p in probs)


def test_sequence_settings_from_the_card_or_the_metas():
    assert sequence_settings({"settings": {"sequence": {"frames": 6, "cameras": 2, "fps": 24}}}, None) == (6, 2, 24.0)
    assert sequence_settings({"settings": {"sequence": {"frames": 0}}}, None) is None  # stills
    assert sequence_settings({"settings": {}}, {"num_frames": 4, "num_cameras": 3, "fps": 30.0}) == (4, 3, 30.0)
    assert sequence_settings(None, {"coords_3d": 0}) is None


# ---------------------------------------------------------------------- verify_dataset: streaming, check_every
@pytest.fixture
def seq_dir(tmp_path, monkeypatch):
    """Three clips (T=8, K=2) of metas on disk; the per-sample checks stubbed to record which samples
    they saw (their own tests are elsewhere), so only the clip checks speak."""
    w = World()
    root = tmp_path / "ds"
    for c in range(3):
        for i, meta in w.metas().items():
            k, t = clip_of(i, w.T, w.K)[1:]
            j = index_of(c, k, t, w.T, w.K)
            write_pickle(root / "train" / "meta" / f"{j:08d}.pkl", meta | {"sequence_id": c}, fsync=False)
    seen: list[int] = []
    monkeypatch.setattr(verify_mod, "verify_sample", lambda root, split, i, hand=None, expected=None, visibility=None,
                        files=None: seen.append(i) or [])
    return root, w, seen


def _problems(root, **kw) -> list[str]:
    return [p for p in verify_dataset(root, **kw).problems if p.startswith("train")]


def test_verify_dataset_checks_clips_whole(seq_dir):
    root, w, seen = seq_dir
    assert _problems(root) == [] and seen == list(range(48))  # no card: the metas' num_frames say it is clips
    seen.clear()
    assert _problems(root, check_every=2) == [] and seen == list(range(0, 16)) + list(range(32, 48))  # clips 0, 2
    # A frame missing from the last clip, a camera moved in clip 2 and a hand jump in clip 0.
    (root / "train" / "meta" / f"{index_of(2, 1, 7, 8, 2):08d}.pkl").unlink()
    p = root / "train" / "meta" / f"{index_of(2, 0, 3, 8, 2):08d}.pkl"
    meta = verify_mod.read_meta_checked(p)
    meta["world_to_cam"] = _moved(w.cams[0, 3], [0.001, 0, 0]).astype(np.float32)
    write_pickle(p, meta, fsync=False)
    probs = _problems(root)
    assert any(x.startswith("train/00000047:") and "missing" in x for x in probs), probs
    assert any(x.startswith("train/00000035 (clip 2, camera 0, frame 3)") and "world_to_cam differs" in x
               for x in probs)
    seen.clear()
    assert [x for x in _problems(root, check_every=3) if "clip 2" in x or "00000047" in x] == []  # clip 2 not read
    assert seen == list(range(16))



# ---------------------------------------------------------------------- a fabricated sequence dataset
T_FAB, K_FAB = 6, 2


@pytest.fixture(scope="module")
def fabricated(tmp_path_factory):
    from obman_gen.dataset.fabricate import fabricate_sequence_dataset

    root = tmp_path_factory.mktemp("seq") / "ds"
    fabricate_sequence_dataset(root, "train", clips=2, frames=T_FAB, cameras=K_FAB, size=64, seed=0)
    return root


def _edit(root, i: int, change) -> None:
    p = root / "train" / "meta" / f"{i:08d}.pkl"
    meta = verify_mod.read_meta_checked(p)
    change(meta)
    write_pickle(p, meta, fsync=False)


def test_the_fabricated_sequence_dataset_verifies_clean(fabricated):
    rep = verify_dataset(fabricated)
    assert rep.ok, rep.problems
    assert rep.samples == {"train": 2 * T_FAB * K_FAB}


def _fault_moved_camera(root):
    i = index_of(1, 1, 4, T_FAB, K_FAB)
    _edit(root, i, lambda m: m["world_to_cam"].__setitem__((0, 3), m["world_to_cam"][0, 3] + 1e-3))
    return i, ("world_to_cam differs from frame 0's",)


def _fault_object_in_approach(root):
    i = index_of(0, 0, 1, T_FAB, K_FAB)
    _edit(root, i, lambda m: m["obj_to_world"].__setitem__((2, 3), m["obj_to_world"][2, 3] + 1e-3))
    return i, ("the object moves during the approach",)


def _fault_missing_frame(root):
    i = index_of(0, 1, 3, T_FAB, K_FAB)
    (root / "train" / "meta" / f"{i:08d}.pkl").unlink()
    return i, ("frame 3 of camera 1 of clip 0 missing",)


def _fault_hand_jump(root):
    i = index_of(1, 0, 2, T_FAB, K_FAB)
    _edit(root, i, lambda m: m.__setitem__("verts_3d", (m["verts_3d"] + np.float32(0.2)).astype(np.float32)))
    return i, ("the hand jumps", "hand_pose/shape/hand_trans reproduce verts_3d only")  # per frame: MANO(pose_t)


def _fault_clip_dict(root):
    i = index_of(1, 1, 5, T_FAB, K_FAB)
    _edit(root, i, lambda m: m["clip"].__setitem__("lift_height_m", m["clip"]["lift_height_m"] + 0.01))
    return i, ("clip dict differs",)


@pytest.mark.parametrize("fault", [_fault_moved_camera, _fault_object_in_approach, _fault_missing_frame,
                                   _fault_hand_jump, _fault_clip_dict])
def test_each_planted_fault_is_reported(fabricated, tmp_path, fault):
    import shutil

    root = tmp_path / "ds"
    shutil.copytree(fabricated, root)
    i, whats = fault(root)
    probs = verify_dataset(root).problems
    for what in whats:
        assert any(p.startswith(f"train/{i:08d}") and what in p for p in probs), (what, probs)
    assert all(p.startswith("train") for p in probs), probs  # nothing else is blamed
    # Only the planted frame is blamed, its other cameras at that frame (which disagree with it) and
    # the next frame of its camera (a jump there is one back); "train: ..." is the split's dense check.
    c, k, t = clip_of(i, T_FAB, K_FAB)
    near = {index_of(c, q, t, T_FAB, K_FAB) for q in range(K_FAB)} | {i + 1}
    named = {int(p.split()[0].split(":")[0].split("/")[1]) for p in probs if not p.startswith("train:")}
    assert named <= near, probs


def test_clip_visibility_is_judged_per_camera_over_its_frames():
    """A camera of an 8-frame clip may fail the still thresholds in floor(0.25 · 8) = 2 frames."""
    from obman_gen.dataset.verify import check_clip_visibility

    two = {1: ["train/00000009: 90 hand pixels < 100", "train/00000010: 80 hand pixels < 100"]}
    assert check_clip_visibility(two, 0, 8, 0.25) == []
    three = {1: two[1] + ["train/00000011: 70 hand pixels < 100"]}
    (msg,) = check_clip_visibility(three, 0, 8, 0.25)
    assert "clip 0, camera 1: 3 of 8 frames" in msg and "at most 2" in msg and "train/00000009" in msg
    assert check_clip_visibility({0: ["x"]}, 3, 8, None)  # the card does not say: none may fail
