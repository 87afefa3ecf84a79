"""Per-face labels of a hand mesh: the four columns of AlignSDF's ``face2label_sealed.npy``, made
from the hand model's own segmentation and rest geometry, so that the embedded hand (whose faces are
its own, not MANO's) gets the same definitions.

Columns (int32):

0. finger: 0 palm, 1 thumb, 2 index, 3 middle, 4 ring, 5 little (the one column readers use).
1. part: 0 palm, then ``3 (finger - 1) + j + 1`` with j = 0 distal, 1 middle, 2 proximal
   (thumb 1-3, index 4-6, middle 7-9, ring 10-12, little 13-15).
2. contact region: 0 none, 1-5 the pads of thumb..little, 6 the palm.
3. seal flag: 1 for the faces that close the wrist.

Definitions, all on the flat rest template (``v_template``, pose zero, mean shape):

* A vertex's part is its dominant skinning joint (:attr:`HandModel.part_labels`). A face's part is
  the majority of its three vertices' parts. When all three differ, it is the one of the three
  with the largest skinning weight summed over the face's vertices.
* A finger's pad direction is where its distal joint's positive flexion moves the fingertip:
  ``flexion axis × (tip − joint)``. This is the palmar side, for either hand and for the thumb too.
  The palm direction is the same construction for the middle finger's MCP. A pad face (contact
  1-5) is a face of that finger's distal part whose normal is within 60° of the pad direction.
  A palm face (contact 6) is a palm-part face whose normal is within 60° of the palm direction
  and whose centroid lies distal of the wrist joint along wrist → middle MCP, not on the forearm
  stump.
* Seal faces. For a hand whose own faces are open (MANO, 1538), they are the faces of ``faces``
  that are not among the model's own: those that
  :func:`obman_gen.geometry.meshing.seal_boundary` added. For a hand whose faces are already
  closed (the embedded hand, 1552), they are the faces of the flat cap that ends the forearm
  stump. That is every face whose three vertices lie proximal of the wrist joint and whose normal
  is within 30° of the forearm direction (middle MCP → wrist). Seal faces get finger, part and
  contact 0, as in the original.
"""
from __future__ import annotations

import numpy as np

from obman_gen.hand.model import HandModel

#: Finger label (1..5) of each finger name of the model's joint names (pinky: the little finger).
FINGER_LABELS = {"thumb": 1, "index": 2, "middle": 3, "ring": 4, "pinky": 5}
PALM_CONTACT = 6
PAD_COS = 0.5  # cos 60°: pads and palm
CAP_COS = np.cos(np.radians(30.0))  # the stump's flat cap


def _unit(x: np.ndarray) -> np.ndarray:
    return x / np.maximum(np.linalg.norm(x, axis=-1, keepdims=True), 1e-300)


def joint_finger_part(model: HandModel) -> np.ndarray:
    """(16,2) int: the (finger, part) labels of each joint's rigid part, by joint name
    (``index1`` proximal .. ``index3`` distal; the wrist is the palm)."""
    out = np.zeros((len(model.joint_names), 2), np.int64)
    for i, name in enumerate(model.joint_names):
        if name == "wrist":
            continue
        finger, level = FINGER_LABELS[name[:-1]], int(name[-1])
        out[i] = finger, 3 * (finger - 1) + (3 - level) + 1
    return out


def face_parts(model: HandModel, faces: np.ndarray) -> np.ndarray:
    """(F,) joint index of each face's rigid part: its vertices' majority; the largest summed
    skinning weight among the three when they all differ."""
    pv = model.part_labels[faces]  # (F,3)
    votes = (pv[:, :, None] == pv[:, None, :]).sum(axis=2)  # (F,3) how many corners share each part
    weight = np.take_along_axis(model.weights[faces].sum(axis=1), pv, axis=1)  # (F,3), each < 3
    # 3 per vote outweighs any summed weight, so the weight only breaks the three-way ties
    return np.take_along_axis(pv, np.argmax(votes * 3.0 + weight, axis=1)[:, None], axis=1)[:, 0]


def _boundary_vertices(faces: np.ndarray) -> np.ndarray:
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    edges, counts = np.unique(e, axis=0, return_counts=True)
    return np.unique(edges[counts == 1])


def seal_faces(model: HandModel, faces: np.ndarray) -> np.ndarray:
    """(F,) bool: the faces of ``faces`` that close the wrist (module docstring)."""
    own = np.asarray(model.faces, np.int64)
    if len(_boundary_vertices(own)):
        key = np.sort(own, axis=1)
        known = {tuple(r) for r in key.tolist()}
        return np.array([tuple(r) not in known for r in np.sort(faces, axis=1).tolist()], bool)
    v, j = model.v_template, model.rest_joints
    wrist = j[model.joint_names.index("wrist")]
    forearm = _unit(wrist - j[model.joint_names.index("middle1")])
    tri = v[faces]
    normal = _unit(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]))
    proximal = ((tri - wrist) @ forearm > 0).all(axis=1)
    return proximal & (normal @ forearm > CAP_COS)


def face_labels(model: HandModel, faces: np.ndarray | None = None) -> np.ndarray:
    """(F,4) int32 [finger, part, contact region, seal flag] of each face of ``faces`` (F,3) (default:
    the model's own), defined in the module docstring. ``faces`` index the model's vertices, so MANO
    sealed by :func:`~obman_gen.geometry.meshing.seal_boundary` (1552 faces) or the embedded hand's."""
    faces = np.asarray(model.faces if faces is None else faces, np.int64)
    if faces.ndim != 2 or faces.shape[1] != 3 or faces.min(initial=0) < 0 or faces.max(initial=0) >= model.n_verts:
        raise ValueError(f"faces must be (F,3) indices of the model's {model.n_verts} vertices")
    names = model.joint_names
    fp = joint_finger_part(model)[face_parts(model, faces)]  # (F,2)
    finger, part = fp[:, 0], fp[:, 1]

    v, joints = model.v_template, model.rest_joints
    tri = v[faces]
    normal = _unit(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]))

    def palmar(joint: str, finger_name: str) -> np.ndarray:
        i = names.index(joint)
        return _unit(np.cross(model.joint_axes[i, 0], v[model.tip_vertex_ids[finger_name]] - joints[i]))

    contact = np.zeros(len(faces), np.int64)
    for name, label in FINGER_LABELS.items():
        pad = (finger == label) & (part == 3 * (label - 1) + 1) & (normal @ palmar(f"{name}3", name) >= PAD_COS)
        contact[pad] = label
    wrist, mcp = joints[names.index("wrist")], joints[names.index("middle1")]
    distal = (tri.mean(axis=1) - wrist) @ _unit(mcp - wrist) > 0
    contact[(finger == 0) & distal & (normal @ palmar("middle1", "middle") >= PAD_COS)] = PALM_CONTACT

    seal = seal_faces(model, faces)
    finger, part, contact = (np.where(seal, 0, x) for x in (finger, part, contact))
    return np.stack([finger, part, contact, seal.astype(np.int64)], axis=1).astype(np.int32)
