"""Mutation check: plant known one-line bugs, one at a time, and show which tests fail.

Each mutation replaces one exact line fragment (it must occur exactly once) in a copy of this
checkout (tracked files and untracked ones git does not ignore, so uncommitted tests count), then
runs pytest on that copy with this venv's Python. A mutation no test notices is "MISSED". The clean
copy runs first on the same tests: a selection that fails unmutated says nothing.

    python bench/mutation_check.py                 # every mutation, on its own tests
    python bench/mutation_check.py NAME [NAME ...] # some of them
    python bench/mutation_check.py --full          # each against the whole suite (slow tests included)
    python bench/mutation_check.py --list

The list below holds the bugs issue 23 found unnoticed (keypoint rows, verify's reprojection
tolerance, the displacement and penetration filters, the HO depth scale, one random stream for
every sample) and one per pinned threshold, order and seed since: add a line when you pin one.
"""
from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Mutation:
    name: str
    path: str  # relative to the checkout
    old: str  # must occur exactly once in the file
    new: str
    tests: tuple[str, ...]  # the tests that should notice (pytest node ids or files)
    why: str = ""


UNTRUSTED, FUZZ = "tests/test_untrusted_datasets.py", "tests/test_fuzz_datasets.py"

MUTATIONS: tuple[Mutation, ...] = (
    # ---- the six of issue 23
    Mutation("keypoints-ring-pinky-swapped", "obman_gen/hand/model.py",
             "        return np.stack(cols, axis=1)",
             "        return np.stack(cols[:13] + cols[17:] + cols[13:17], axis=1)",
             ("tests/test_keypoint_order.py", "tests/test_render_pipeline.py::test_shard_renders_valid_obman_samples"),
             "ObMan's classic bug: the ring and little finger rows of the 21 keypoints exchanged"),
    Mutation("fingers-order-swapped", "obman_gen/hand/schema.py",
             'FINGERS: tuple[str, ...] = ("thumb", "index", "middle", "ring", "pinky")',
             'FINGERS: tuple[str, ...] = ("thumb", "index", "middle", "pinky", "ring")',
             ("tests/test_keypoint_order.py",), "the same swap in the schema's finger order"),
    Mutation("verify-reprojection-100x", "obman_gen/dataset/verify.py",
             "REPROJECTION_TOL_PX = 1e-3", "REPROJECTION_TOL_PX = 1e-1",
             ("tests/test_verify_checks.py",), "verify's reprojection tolerance loosened 100x"),
    Mutation("sim-displacement-ignored", "grasp_planner/planner.py",
             "            if max_disp is not None and c.sim_displacement > max_disp:",
             "            if False:",
             ("tests/test_planner_thresholds.py",), "the simulated-displacement filter ignored"),
    Mutation("penetration-10x", "grasp_planner/planner.py",
             "        if c.penetration > params.max_penetration:",
             "        if c.penetration > 10 * params.max_penetration:",
             ("tests/test_planner_thresholds.py",), "the penetration limit loosened 10x"),
    Mutation("ho-depth-1.01", "render/engine.py",
             "                depth=p.depth,",
             '                depth=p.depth * (1.01 if v == "HO" else 1.0),',
             ("tests/test_render_pipeline.py::test_shard_renders_valid_obman_samples",),
             "the HO depth scaled by 1.01 (EXR and 8-bit alike)"),
    Mutation("one-random-stream", "render/sample.py",
             "        rng = derive_rng(self.cfg.seed, stage, scene_id, attempt)",
             "        rng = derive_rng(self.cfg.seed, stage, 0, attempt)",
             ("tests/test_render_thresholds.py",), "every sample index gets the same random stream"),
    # ---- the renderer's thresholds, orders and seeds
    Mutation("view-stream-ignores-view", "render/sample.py",
             'f"render/{self.split}/view", f"{scene_id}/{view}", cam_attempt)',
             'f"render/{self.split}/view", f"{scene_id}", cam_attempt)',
             ("tests/test_render_thresholds.py",), "every view of a scene gets the same camera stream"),
    Mutation("scene-budget-minus-one", "render/sample.py",
             "        for attempt in range(r.max_attempts):",
             "        for attempt in range(r.max_attempts - 1):",
             ("tests/test_render_thresholds.py",), "a scene gives up one attempt early"),
    Mutation("hand-pixels-at-threshold-rejected", "render/filters.py",
             "        if self.hand_pixels < min_hand:",
             "        if self.hand_pixels <= min_hand:",
             ("tests/test_render_thresholds.py",), "exactly min_hand_pixels hand pixels rejected"),
    Mutation("visibility-at-threshold-rejected", "render/filters.py",
             "        if self.ratio < min_ratio:",
             "        if self.ratio <= min_ratio:",
             ("tests/test_render_thresholds.py",), "exactly min_obj_visibility rejected"),
    Mutation("prepass-margin-1pct", "render/prepass.py",
             "    pixels_frac: float = 0.02  # of the pixel threshold",
             "    pixels_frac: float = 0.01  # of the pixel threshold",
             ("tests/test_render_thresholds.py",), "the pre-pass trusts predictions closer to a threshold"),
    # ---- the planner's other thresholds
    Mutation("contact-tol-1.5x", "grasp_planner/planner.py",
             "    contact_tol: float = 0.002  # metres: a part this close is in contact",
             "    contact_tol: float = 0.003  # metres: a part this close is in contact",
             ("tests/test_planner_thresholds.py",), "a part 2.5 mm away credited as in contact"),
    Mutation("squeeze-margin-0", "grasp_planner/planner.py",
             "def _squeezed(hand: RigidHand, R: np.ndarray, P: np.ndarray, margin: float = 0.001) -> bool:",
             "def _squeezed(hand: RigidHand, R: np.ndarray, P: np.ndarray, margin: float = 0.0) -> bool:",
             ("tests/test_planner_thresholds.py",), "a fingertip 0.5 mm inside the palm called squeezed"),
    Mutation("touch-tol", "grasp_planner/autograsp.py",
             "    touch_tol: float = 0.0015  # metres: a part this close counts as touching",
             "    touch_tol: float = 0.0017  # metres: a part this close counts as touching",
             ("tests/test_planner_thresholds.py",), "closing's touch tolerance 1.5 -> 1.7 mm"),
    Mutation("collision-tol", "grasp_planner/energy.py",
             "COLLISION_TOL = 0.001", "COLLISION_TOL = 0.0012",
             ("tests/test_planner_thresholds.py",), "the search's collision tolerance 1 -> 1.2 mm"),
    Mutation("zone-radius", "grasp_planner/contact_zones.py",
             "ZONE_RADIUS_M = 0.003", "ZONE_RADIUS_M = 0.0032",
             ("tests/test_planner_thresholds.py",), "contact zones' vertex radius 3 -> 3.2 mm"),
    # ---- verify's other tolerances
    Mutation("verify-hand-tol-10x", "obman_gen/dataset/verify.py",
             "HAND_TOL_M = 1e-4", "HAND_TOL_M = 1e-3",
             ("tests/test_verify_checks.py",), "the keypoint and vertex tolerance loosened 10x"),
    Mutation("verify-depth-geometry-10x", "obman_gen/dataset/verify.py",
             "DEPTH_GEOMETRY_TOL_M = 0.5e-3", "DEPTH_GEOMETRY_TOL_M = 5e-3",
             ("tests/test_verify_checks.py",), "the depth-against-geometry tolerance loosened 10x"),
    Mutation("original-obman-tips", "obman_gen/dataset/verify.py",
             '        convention = "obman"', '        convention = "manopth"',
             ("tests/test_keypoint_order.py",), "original ObMan metas checked against manopth's fingertips"),
    # ---- the added annotations
    Mutation("contact-threshold-2x", "obman_gen/dataset/contacts.py",
             "CONTACT_THRESHOLD_M = 0.002", "CONTACT_THRESHOLD_M = 0.004",
             ("tests/test_annotations.py",), "hand_contact's 2 mm doubled"),
    Mutation("skin-tolerance-2x", "obman_gen/dataset/keypoint_visibility.py",
             "SKIN_TOLERANCE_M = 0.005", "SKIN_TOLERANCE_M = 0.01",
             ("tests/test_annotations.py",), "keypoint visibility's own-skin tolerance doubled"),
    # ---- SDF samples and exports
    Mutation("sdf-margin-dropped", "obman_gen/geometry/sdf_sampling.py",
             "BUFFER = 1.03", "BUFFER = 1.0",
             ("tests/test_sdf_sampling.py",), "the normalisation's 3% margin dropped"),
    Mutation("sdf-ties-by-search", "obman_gen/geometry/sdf_sampling.py",
             "    near = _labels_of(labels, canonical_faces(hand_near, hand_faces))",
             "    near = _labels_of(labels, hand_near.face)",
             ("tests/test_sdf_sampling.py",), "labels of whichever tied face the search met first"),
    Mutation("sdf-tie-rule-vertex", "obman_gen/geometry/distance.py",
             "        out[on] = lowest_at_vertex[corners[on, k]]", "        out[on] = closest.face[on]",
             ("tests/test_sdf_sampling.py",), "the tie rule skipped at vertices"),
    Mutation("verify-sdf-100x", "obman_gen/dataset/verify.py",
             "SDF_TOL = 1e-5", "SDF_TOL = 1e-3",
             ("tests/test_export_sdf.py::test_verify_checks_the_render_time_sdf_files",),
             "verify's SDF distance tolerance loosened 100x"),
    # ---- clips (issue 27)
    Mutation("clip-penetration-10x", "grasp_planner/motion.py",
             "        if worst <= params.max_penetration_mm:",
             "        if worst <= 10 * params.max_penetration_mm:",
             ("tests/test_motion.py",), "a clip frame's penetration limit loosened 10x"),
    Mutation("clip-lift-slip-ignored", "grasp_planner/motion.py",
             "        if slip > params.max_lift_displacement_mm:",
             "        if False:",
             ("tests/test_motion.py",), "the lift's slip limit ignored"),
    Mutation("lift-acceleration-sign", "grasp_planner/motion.py",
             "    return -(GRAVITY + acc)[:, None] * up[None]",
             "    return -(GRAVITY - acc)[:, None] * up[None]",
             ("tests/test_motion.py",), "the lift's acceleration subtracted from gravity"),
    Mutation("object-moves-while-closing", "grasp_planner/motion.py",
             "    lift = lift_height * smoothstep((u - c) / (1.0 - c))",
             "    lift = lift_height * smoothstep((u - a) / (1.0 - a))",
             ("tests/test_motion.py", "tests/test_sequence_render.py"), "the object lifts before the grasp is reached"),
    Mutation("body-not-carried", "render/sequence.py",
             "            d = trans_t - trans0",
             "            d = 0.0 * (trans_t - trans0)",
             ("tests/test_sequence_render.py",), "the body left behind by the moving wrist"),
    Mutation("shaped-wrist-ignored", "render/sampling.py",
             "        J0 = self.model.rest_joints_of(betas)[0]",
             "        J0 = self.model.rest_joints[0]",
             ("tests/test_hand_shapes.py",), "the camera-frame translation taken about the mean hand's wrist"),
    Mutation("shape-not-rendered", "render/sampling.py",
             "        return None if look.betas is None else look.betas[None]",
             "        return None",
             ("tests/test_hand_shapes.py",), "the grasp's hand shape dropped from the rendered hand"),
    Mutation("verify-seq-pose-100x", "obman_gen/dataset/verify.py",
             "SEQ_POSE_TOL = 1e-5", "SEQ_POSE_TOL = 1e-3",
             ("tests/test_verify_sequences.py",), "verify's clip pose tolerance (static camera, resting object) loosened 100x"),
    Mutation("verify-seq-hand-world-100x", "obman_gen/dataset/verify.py",
             "SEQ_HAND_WORLD_TOL_M = 1e-5", "SEQ_HAND_WORLD_TOL_M = 1e-3",
             ("tests/test_verify_sequences.py",), "verify's one-hand-in-the-world tolerance loosened 100x"),
    Mutation("verify-seq-speed-10x", "obman_gen/dataset/verify.py",
             "MAX_SPEED_M_S = 5.0", "MAX_SPEED_M_S = 50.0",
             ("tests/test_verify_sequences.py",), "verify's jump bound loosened 10x"),
    Mutation("verify-orbit-turn-3x", "obman_gen/dataset/verify.py",
             "ORBIT_MAX_DEG_PER_FRAME = 10.0", "ORBIT_MAX_DEG_PER_FRAME = 30.0",
             ("tests/test_verify_sequences.py",), "verify's orbiting camera turn bound loosened 3x"),
    # ---- grasp types (issue 28)
    Mutation("grasp-type-power-one-finger", "grasp_planner/grasp_type.py",
             "POWER_MIN_FINGERS = 2", "POWER_MIN_FINGERS = 1",
             ("tests/test_grasp_type.py",), "the palm with a single finger counted as power"),
    Mutation("grasp-type-wrap-two-fingers", "grasp_planner/grasp_type.py",
             "WRAP_MIN_FINGERS = 3", "WRAP_MIN_FINGERS = 2",
             ("tests/test_grasp_type.py",), "two proximal phalanges without the palm counted as a power wrap"),
    Mutation("grasp-type-thumb-30deg", "grasp_planner/grasp_type.py",
             "THUMB_ABDUCTED_MIN_DEG = 26.0", "THUMB_ABDUCTED_MIN_DEG = 30.0",
             ("tests/test_grasp_type.py",), "the thumb's abduction threshold raised 4 degrees"),
    Mutation("grasp-type-thenar-not-palm", "grasp_planner/grasp_type.py",
             'PALM_PARTS = ("wrist", "thumb1")', 'PALM_PARTS = ("wrist",)',
             ("tests/test_grasp_type.py",), "the thumb's metacarpal (thenar eminence) no longer the palm's"),
    Mutation("grasp-type-precision-middle-phalanx", "grasp_planner/grasp_type.py",
             "~(prox | mid).any(axis=1)", "~prox.any(axis=1)",
             ("tests/test_grasp_type.py",), "a middle phalanx allowed in a precision grasp"),
    Mutation("grasp-type-thumb-wrong-bone", "grasp_planner/grasp_type.py",
             't1, t2 = model.joint_names.index("thumb1"), model.joint_names.index("thumb2")',
             't1, t2 = model.joint_names.index("thumb2"), model.joint_names.index("thumb3")',
             ("tests/test_grasp_type.py",), "the thumb's abduction read off its proximal phalanx"),
    Mutation("grasp-type-palm-normal-flipped", "grasp_planner/grasp_type.py",
             "    return n / np.linalg.norm(n)", "    return -n / np.linalg.norm(n)",
             ("tests/test_grasp_type.py",), "the palm's normal pointing out of the back of the hand"),
    Mutation("grasp-types-filter-ignored", "grasp_planner/planner.py",
             "    if params.types is not None:", "    if False:",
             ("tests/test_grasp_type.py::test_a_precision_run_keeps_only_precision_grasps",),
             "grasps.types not applied"),
    Mutation("grasp-types-resume-ignores-types", "grasp_planner/run.py",
             "    return set(planned or GRASP_TYPES) == set(types or GRASP_TYPES)", "    return True",
             ("tests/test_grasp_type.py",), "a file planned for other types resumed"),
    Mutation("grasp-type-meta-swapped", "render/write.py",
             '"grasp_type": grasp_type, "grasp_thumb": grasp_thumb,',
             '"grasp_type": grasp_thumb, "grasp_thumb": grasp_type,',
             ("tests/test_grasp_type.py::test_rendered_samples_carry_their_grasps_type",),
             "the meta's grasp type and thumb exchanged"),
    Mutation("grasp-types-report-shares", "obman_gen/viz/report.py",
             "            w = counts.get(t, 0) / max(n, 1) * pw",
             "            w = counts.get(t, 0) / max(len(counts), 1) * pw",
             ("tests/test_report.py::test_report_shows_grasp_types_per_category",),
             "the report's type segments not shares of the category's samples"),
    # ---- large objects (issue 28)
    Mutation("width-limit-0.8-of-span", "grasp_planner/object_mesh.py",
             "ENCLOSE_FRACTION = 0.7", "ENCLOSE_FRACTION = 0.8",
             ("tests/test_large_objects.py", "tests/test_planner_thresholds.py"),
             "the default width limit raised from 152 to 174 mm (a 16 cm object planned)"),
    Mutation("hand-span-flat-hand", "grasp_planner/object_mesh.py",
             "    pose = np.concatenate([np.zeros(3), spread_posture(model, shape)])[None]",
             "    pose = np.zeros((1, 48))",
             ("tests/test_large_objects.py", "tests/test_planner_thresholds.py"),
             "the hand's span measured on the flat hand (the limit back to 101 mm)"),
    Mutation("spread-search-off", "grasp_planner/planner.py",
             "    spread = params.spread_min_width is not None and narrowest_width(mesh) >= params.spread_min_width",
             "    spread = False",
             ("tests/test_large_objects.py",), "large objects searched from the library's curled mean"),
    Mutation("spread-thumb-in-the-palm-plane", "grasp_planner/rigid_hand.py",
             "    thumb: tuple[float, float, float] = (0.0, 0.5, 0.4)",
             "    thumb: tuple[float, float, float] = (0.0, 0.0, 0.4)",
             ("tests/test_large_objects.py",), "the pre-shape's thumb not abducted"),
    Mutation("spread-fingers-not-spread", "grasp_planner/rigid_hand.py",
             "        ang[j - 1, 1] = shape.spread * (lim[j, 1, 1] if sign > 0 else lim[j, 1, 0]) * abs(sign)",
             "        ang[j - 1, 1] = 0.0",
             ("tests/test_large_objects.py",), "the pre-shape's fingers not abducted"),
    Mutation("straddle-off", "grasp_planner/annealing.py",
             "    k = int(round(params.oppose_share * n))", "    k = 0",
             ("tests/test_large_objects.py",), "no chain started straddling the object"),
    Mutation("straddle-from-any-side", "grasp_planner/annealing.py",
             "        if params.support is not None:", "        if False:",
             ("tests/test_large_objects.py",), "straddling chains approach from above too"),
    Mutation("back-off-into-the-object", "grasp_planner/planner.py",
             "        trans[bad] -= n_world[bad] * step", "        trans[bad] += n_world[bad] * step",
             ("tests/test_large_objects.py",), "an opened start in collision pushed further in"),
    # ---- hand shapes in the planner, both hands (issue 28)
    Mutation("shape-penetration-on-mean-hand", "grasp_planner/planner.py",
             "        verts = model.forward(pose=c.mano_pose[None], trans=c.trans[None], betas=_row(betas)).verts[0]",
             "        verts = model.forward(pose=c.mano_pose[None], trans=c.trans[None]).verts[0]",
             ("tests/test_hand_shapes.py",), "a shaped grasp's penetration measured on the mean hand"),
    Mutation("shape-contacts-on-mean-hand", "grasp_planner/planner.py",
             "trans=trans, betas=_row(betas)).verts", "trans=trans).verts",
             ("tests/test_hand_shapes.py",), "a shaped grasp's contacts credited on the mean hand"),
    Mutation("shape-one-draw-per-object", "grasp_planner/run.py",
             'f"grasps/shape/{model.side}", object_id, k)', 'f"grasps/shape/{model.side}", object_id, 0)',
             ("tests/test_hand_shapes.py",), "every grasp of an object given the same hand shape"),
    Mutation("both-hands-side-share-flipped", "render/sample.py",
             '        return "right" if u < self.cfg.hand.right_share else "left"',
             '        return "left" if u < self.cfg.hand.right_share else "right"',
             ("tests/test_both_hands.py",), "hand.right_share read as the left hand's share"),
    Mutation("left-hand-body-not-mirrored", "render/body_scene.py",
             '        mirrored = self.hand.side == "left"', "        mirrored = False",
             ("tests/test_both_hands.py",), "a left hand held by a right arm"),
    # ---- render cost (issue 29)
    Mutation("crop-cuts-the-silhouette", "render/engine.py",
             "CROP_MARGIN_PX = 8", "CROP_MARGIN_PX = -2",
             ("tests/test_render_engine.py",), "the crop box smaller than what the view shows"),
    Mutation("crop-border-upside-down", "render/blender_scene.py",
             "    r.border_min_y, r.border_max_y = (h - y1) / h, (h - y0) / h",
             "    r.border_min_y, r.border_max_y = y0 / h, y1 / h",
             ("tests/test_render_engine.py",), "Blender's border taken from the top, not the bottom"),
    Mutation("aux-samples-ignored", "render/engine.py",
             '            self.scene.cycles.samples = self.samples if v == "HO" else self.aux_samples',
             "            self.scene.cycles.samples = self.samples",
             ("tests/test_render_engine.py",), "H and O rendered at HO's sample count"),
    # ---- issue 30: untrusted datasets
    Mutation("links-followed", "obman_gen/confined.py",
             "        if not self.follow_links:\n            cur = base", "        if False:\n            cur = base",
             (UNTRUSTED,), "symbolic links inside a dataset followed without the flag"),
    Mutation("names-may-leave", "obman_gen/confined.py",
             '                   or any(p in ("..", "") for p in parts))', "                   and False)",
             (UNTRUSTED,), "a name with '..' or an absolute one joined as it is"),
    Mutation("image-pixels-unchecked", "obman_gen/dataset/decode.py",
             "    check_pixels(*size, max_side=max_side)", "    pass", (UNTRUSTED,),
             "a JPEG or PNG decoded whatever size its header declares"),
    Mutation("exr-window-unchecked", "obman_gen/dataset/decode.py",
             '    check_pixels(shape[1], shape[0], "EXR data window", max_side)', "    pass", (UNTRUSTED,),
             "an EXR decoded whatever data window its header declares"),
    Mutation("object-arrays-allowed", "obman_gen/dataset/decode.py",
             "        if obj.dtype.hasobject:", "        if False:", (UNTRUSTED,),
             "a pickled array of Python objects accepted"),
    Mutation("non-finite-values-accepted", "obman_gen/dataset/values.py",
             "    if not np.isfinite(arr).all():", "    if False:", (UNTRUSTED,),
             "NaN and infinite meta values handed on"),
    Mutation("seals-unchecked", "obman_gen/checksums.py",
             "    return None if ok else", "    return None if True else", (FUZZ,),
             "a JSON file's own checksum never compared"),
    Mutation("loader-checksums-ignored", "obman_gen/loader/records.py",
             "            if want is not None and hashlib.sha256(data).hexdigest() != want:", "            if False:",
             (FUZZ,), "checksums=True reads a damaged file without a word"),
    Mutation("record-of-another-shard", "obman_gen/dataset/verify.py",
             """        if f"shard_{int(rec['shard']):04d}.json" != name:""", "        if False:", (FUZZ,),
             "a shard record swapped with another passes verify"),
)


def _copy_tree(dst: Path) -> None:
    files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard", "-z"], cwd=ROOT, check=True,
                           capture_output=True).stdout.decode().split("\0")
    for rel in filter(None, files):
        src = ROOT / rel
        if src.is_file():
            (dst / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dst / rel)


def _plant(tree: Path, m: Mutation) -> None:
    p = tree / m.path
    text = p.read_text()
    n = text.count(m.old)
    if n != 1:
        raise SystemExit(f"{m.name}: {m.path} holds the line {m.old!r} {n} times (must be once): update the list")
    p.write_text(text.replace(m.old, m.new))


def _pytest(tree: Path, tests: tuple[str, ...]) -> tuple[int, list[str], float]:
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-rf", *tests],
                       cwd=tree, capture_output=True, text=True)
    failed = re.findall(r"^FAILED (\S+)", r.stdout, re.M) + re.findall(r"^ERROR (\S+)", r.stdout, re.M)
    return r.returncode, failed, time.perf_counter() - t0


def run(mutations: list[Mutation], full: bool) -> int:
    base = Path(tempfile.mkdtemp(prefix="obman_mut_"))
    clean = base / "clean"
    _copy_tree(clean)
    # The copy's packages must be the ones imported (the venv's install is editable, of this checkout).
    where = subprocess.run([sys.executable, "-c", "import obman_gen; print(obman_gen.__file__)"], cwd=clean,
                           capture_output=True, text=True).stdout.strip()
    if not where.startswith(str(clean)):
        raise SystemExit(f"the copy imports obman_gen from {where}, not {clean}")
    selections = {("tests",) if full else m.tests for m in mutations}
    for sel in sorted(selections):
        rc, failed, dt = _pytest(clean, sel)
        print(f"clean tree on {' '.join(sel)}: {'passes' if rc == 0 else 'FAILS ' + ', '.join(failed)} ({dt:.0f} s)")
        if rc != 0:
            return 2
    missed = 0
    for m in mutations:
        tree = base / m.name
        shutil.copytree(clean, tree)
        _plant(tree, m)
        rc, failed, dt = _pytest(tree, ("tests",) if full else m.tests)
        if rc == 0:
            missed += 1
        verdict = "caught by " + ", ".join(failed[:6]) + (f" (+{len(failed) - 6} more)" if len(failed) > 6 else "") \
            if rc else "MISSED"
        print(f"{m.name:32s} {verdict} ({dt:.0f} s)")
        shutil.rmtree(tree, ignore_errors=True)
    shutil.rmtree(base, ignore_errors=True)
    print(f"{len(mutations) - missed} of {len(mutations)} mutations caught, {missed} missed")
    return 1 if missed else 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*", help="mutations to plant (default: all)")
    ap.add_argument("--full", action="store_true", help="run the whole suite for each mutation")
    ap.add_argument("--list", action="store_true", help="list the mutations and exit")
    a = ap.parse_args()
    if a.list:
        for m in MUTATIONS:
            print(f"{m.name:32s} {m.path}: {m.why}")
        return 0
    by_name = {m.name: m for m in MUTATIONS}
    unknown = [n for n in a.names if n not in by_name]
    if unknown:
        raise SystemExit(f"unknown mutations {unknown}; --list shows them")
    return run([by_name[n] for n in a.names] if a.names else list(MUTATIONS), a.full)


if __name__ == "__main__":
    sys.exit(main())
