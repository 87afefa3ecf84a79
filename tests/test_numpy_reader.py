"""The numpy reader (``read_sample``, ``SampleReader``) is ``ObManDataset`` before tensors, and the
extras say in one line what a missing package, an old torch or an unsupported Python needs."""
from __future__ import annotations

import importlib.metadata
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from obman_gen.dataset.fabricate import fabricate_dataset
from obman_gen.extras import MissingExtraError, python_problem, require
from obman_gen.loader import ObManDataset, SampleReader, read_sample

IDS = [0, 2, 3]
ORIGINAL = (2,)  # one sample the original generator's way (Python 2 pickle, no EXR)


@pytest.fixture(scope="module")
def root(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("numpy_reader") / "ds"
    fabricate_dataset(root, "train", IDS, size=96, original_ids=ORIGINAL)
    return root


def assert_same_sample(arrays: dict, tensors: dict) -> None:
    """Same keys; each array equals its tensor in shape, dtype and every value; the rest equal."""
    assert arrays.keys() == tensors.keys()
    for key, a in arrays.items():
        t = tensors[key]
        if isinstance(a, np.ndarray):
            assert isinstance(t, torch.Tensor), key
            b = t.numpy()
            assert (a.shape, a.dtype) == (b.shape, b.dtype), key
            np.testing.assert_array_equal(a, b, err_msg=key)
        else:
            assert not isinstance(t, torch.Tensor) and type(a) is type(t) and a == t, key


@pytest.mark.parametrize("mode", ["all", "hand", "obj"])
def test_read_sample_is_obmandataset_before_tensors(root, mode):
    ds = ObManDataset(root, "train", mode=mode, n_obj_points=40, seed=3)
    for k in range(len(IDS)):
        s = read_sample(root, "train", k, mode=mode, n_obj_points=40, seed=3)
        assert s["index"] == IDS[k]
        assert_same_sample(s, ds[k])
    assert read_sample(root, "train", -1, mode=mode)["index"] == IDS[-1]  # positions, as ObManDataset's


def test_a_cropped_augmented_reader_is_the_datasets_pipeline(root):
    opts = dict(crop="hand", image_size=64, augment=True, seed=5, return_obj_mesh=True)
    reader, ds = SampleReader(root, "train", **opts), ObManDataset(root, "train", **opts)
    for epoch in (0, 1):
        reader.set_epoch(epoch)
        ds.set_epoch(epoch)
        for k in range(len(IDS)):
            assert_same_sample(reader[k], ds[k])
    assert reader[0]["image"].shape == (3, 64, 64)


def test_read_sample_refuses_crops_and_out_of_range(root):
    with pytest.raises(TypeError, match="SampleReader"):
        read_sample(root, "train", 0, crop="hand")
    with pytest.raises(IndexError, match="out of range"):
        read_sample(root, "train", len(IDS))


def test_a_sample_edited_in_place_leaves_the_next_read_alone(root):
    reader = SampleReader(root, "train")
    first = reader[0]
    before = {k: v.copy() for k, v in first.items() if isinstance(v, np.ndarray)}
    for v in first.values():
        if isinstance(v, np.ndarray) and v.dtype.kind == "f":
            v *= 1000.0
    again = reader[0]
    for k, v in before.items():
        np.testing.assert_array_equal(again[k], v, err_msg=k)


def test_too_old_a_torch_is_named_with_the_range(monkeypatch):
    real = importlib.metadata.version
    monkeypatch.setattr(importlib.metadata, "version", lambda d: "1.13.1+cpu" if d == "torch" else real(d))
    with pytest.raises(MissingExtraError, match=r"^ObManDataset needs torch >= 2\.1 \(this environment has "
                                                r"1\.13\.1\); run: pip install 'torch>=2\.1'$"):
        require("torch", "ObManDataset")
    monkeypatch.setattr(importlib.metadata, "version", lambda d: "2.1.0" if d == "torch" else real(d))
    require("torch", "ObManDataset")  # the floor itself is enough


@pytest.mark.parametrize("extra, version, ok", [
    ("render", (3, 11), True), ("render", (3, 12), False), ("render", (3, 13), False), ("render", (3, 10), False),
    ("grasps", (3, 11), True), ("grasps", (3, 10), True), ("grasps", (3, 12), False),
    ("torch", (3, 13), True), ("view", (3, 13), True), ("smplh", (3, 10), True),
])
def test_each_extra_names_its_python(extra, version, ok):
    problem = python_problem(extra, version)
    assert (problem is None) == ok
    if not ok:
        assert "needs Python 3.11" in problem and f"this is Python {version[0]}.{version[1]}" in problem
        assert "\n" not in problem and ("bpy" in problem if extra == "render" else "pybullet" in problem)


def test_a_missing_generator_package_on_a_newer_python_names_the_python(monkeypatch):
    """On 3.13, pip skipped bpy (the extra's marker): the stage says which Python, not which pip install."""
    import obman_gen.extras as extras

    monkeypatch.setattr(sys, "version_info", (3, 13, 0, "final", 0))
    monkeypatch.setitem(extras.EXTRAS, "render", ("bpy", "a_package_that_is_not_installed"))
    with pytest.raises(MissingExtraError, match=r"^render needs Python 3\.11 \(bpy 5\.0\.1.*this is Python 3\.13"):
        require("render")
