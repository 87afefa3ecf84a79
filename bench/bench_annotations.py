"""Cost of obman-gen's added annotations per sample: the exact contact maps (778 hand vertices
against an object at the 5000-face mesh budget, 3000 surface points against the hand), keypoint
visibility and boxes at 256², and verify's subset recheck of the contact maps."""
from __future__ import annotations

import time

import numpy as np
import trimesh

from obman_gen.dataset.boxes import sample_boxes
from obman_gen.dataset.contacts import contact_maps
from obman_gen.dataset.keypoint_visibility import keypoint_visibility
from obman_gen.dataset.verify import CONTACT_STRIDE
from obman_gen.geometry.distance import signed_distance
from obman_gen.hand import load_hand_model
from obman_gen.seeding import derive_rng


def _best_of(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def measure(repeats: int = 3) -> dict:
    """Seconds per sample (best of ``repeats``) of each annotation, on a hand cupped round a ball."""
    model = load_hand_model("right")
    rng = derive_rng(0, "bench_annotations")
    hand = model.forward(pose=np.r_[np.zeros(3), 0.3 * np.abs(rng.normal(size=45))][None]).verts[0]
    ball = trimesh.creation.icosphere(4, radius=0.04)  # 5120 faces: at the object face budget
    centre = hand.mean(0) + np.array([0.0, -0.045, 0.0])
    obj_v, obj_f = ball.vertices + centre, ball.faces
    pts = trimesh.sample.sample_surface(ball, 3000, seed=0)[0] + centre
    res = {"hand_faces": len(model.faces), "obj_faces": len(obj_f), "surface_points": len(pts)}
    res["contact_maps_s"] = _best_of(lambda: contact_maps(hand, model.faces, obj_v, obj_f, pts), repeats)
    sub_h, sub_p = hand[::CONTACT_STRIDE], pts[::CONTACT_STRIDE]
    res["verify_contacts_s"] = _best_of(lambda: (signed_distance(sub_h, obj_v, obj_f),
                                                 signed_distance(sub_p, hand, model.faces)), repeats)
    depth = rng.uniform(0.5, 0.8, (256, 256)).astype(np.float32)
    labels = rng.choice(np.array([0, 22, 24, 100], np.uint8), (256, 256))
    uv, xyz = rng.uniform(0, 256, (21, 2)), np.c_[rng.normal(size=(21, 2)) * 0.05, -rng.uniform(0.5, 0.8, 21)]
    res["image_annotations_s"] = _best_of(lambda: (keypoint_visibility(uv, xyz, depth, labels, "right", hand,
                                                                       model.faces),
                                                   sample_boxes(labels, labels, "right")), repeats)
    return res


def main() -> None:
    r = measure()
    print(f"contact maps: {r['contact_maps_s']:.2f} s/sample (hand {r['hand_faces']} faces, object "
          f"{r['obj_faces']} faces, {r['surface_points']} surface points)")
    print(f"verify's contact recheck (every {CONTACT_STRIDE}th point): {r['verify_contacts_s']:.2f} s/sample")
    print(f"keypoint visibility + boxes at 256x256: {1e3 * r['image_annotations_s']:.2f} ms/sample")


if __name__ == "__main__":
    main()
