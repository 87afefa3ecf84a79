"""The 21 keypoints' rows: the layout's written-out order, the hand schema's, and the anatomy they
name (ObMan's classic bug exchanged the ring and little finger rows)."""
from __future__ import annotations

import numpy as np
import pytest

from obman_gen.dataset.layout import KEYPOINT_ORDER
from obman_gen.dataset.verify import keypoints_by_name
from obman_gen.hand.schema import KEYPOINT_NAMES, ROOT_KEYPOINT


def test_schema_order_is_the_layout_order():
    assert KEYPOINT_NAMES == KEYPOINT_ORDER
    assert KEYPOINT_ORDER[ROOT_KEYPOINT] == "middle1"


@pytest.mark.parametrize("side", ["right", "left"])
def test_keypoints_follow_the_anatomy(side, hand_model, left_hand_model):
    """On the flat hand: the MCP rows run across the palm index, middle, ring, pinky (each farther
    from the index MCP); every finger's rows run from its MCP outwards to its tip vertex; the hand's
    keypoints are its joints and tips looked up by name."""
    model = hand_model if side == "right" else left_hand_model
    rng = np.random.default_rng(0)
    for pose in (np.zeros(48), np.concatenate([rng.normal(scale=0.5, size=3), rng.normal(scale=0.1, size=45)])):
        out = model.forward(pose=pose[None])
        kp = out.keypoints[0]
        np.testing.assert_array_equal(kp, keypoints_by_name(model, out.verts[0], out.joints[0]))
    kp = model.forward(pose=np.zeros((1, 48))).keypoints[0]
    row = {n: kp[i] for i, n in enumerate(KEYPOINT_ORDER)}
    across = [np.linalg.norm(row[f"{f}1"] - row["index1"]) for f in ("index", "middle", "ring", "pinky")]
    assert np.all(np.diff(across) > 0.01), across  # about 2 cm between neighbouring MCPs
    for finger in ("thumb", "index", "middle", "ring", "pinky"):
        chain = [row[f"{finger}{k}"] for k in ("1", "2", "3", "_tip")]
        out_from_wrist = [np.linalg.norm(p - row["wrist"]) for p in chain]
        assert np.all(np.diff(out_from_wrist) > 0.005), (finger, out_from_wrist)
        np.testing.assert_array_equal(row[f"{finger}_tip"], model.v_template[model.tip_vertex_ids[finger]])


def test_verify_takes_the_tips_the_sample_names(hand_model):
    """A sample's fingertips are the convention its meta records; an original ObMan meta (no
    ``tip_convention``) on real MANO used ObMan's ids; the embedded hand uses its own."""
    import dataclasses

    from obman_gen.dataset.verify import sample_tip_ids
    from obman_gen.hand.schema import MANO_TIP_IDS_MANOPTH, MANO_TIP_IDS_OBMAN, MANO_TIP_IDS_SMPLX

    assert sample_tip_ids(hand_model, {"tip_convention": "embedded"}) == hand_model.tip_vertex_ids
    mano = dataclasses.replace(hand_model, source="mano", tip_convention="manopth",
                               tip_vertex_ids=dict(MANO_TIP_IDS_MANOPTH))
    assert sample_tip_ids(mano, {}) == MANO_TIP_IDS_OBMAN
    assert sample_tip_ids(mano, {"tip_convention": "manopth"}) == MANO_TIP_IDS_MANOPTH
    assert sample_tip_ids(mano, {"tip_convention": "smplx"}) == MANO_TIP_IDS_SMPLX
    assert sample_tip_ids(mano, {"tip_convention": "obman"})["thumb"] == 744
