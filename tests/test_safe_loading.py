"""No code runs from a data file. Every reader gets a crafted pickle whose payload would create
a file: the file must not appear, and the error must name the data file and the refused
``module.name``. The project's real files (Python-2-style meta, chumpy-style MANO / SMPL+H
pickles, the embedded hand, checkpoints) still load."""
from __future__ import annotations

import os
import pickle
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from chumpy_pickle import pickle_with_chumpy
from obman_gen.loader import ObManDataset, ObManSampleError
from obman_gen.dataset.fabricate import fabricate_dataset
from obman_gen.dataset.verify import verify_dataset
from obman_gen.hand import MANOFileError, load_hand_model
from obman_gen.safe_pickle import UnsafePickleError, safe_load, safe_loads

OPEN = f"{open.__module__}.open"  # io.open
SYSTEM = f"{os.system.__module__}.system"  # posix.system
ORIGINAL = (1,)  # sample 1 is written the original generator's way (Python 2 pickles)


class _Opens:
    """Unpickling this calls open(target, 'w'): the file appears iff the reader ran it."""

    def __init__(self, target: Path):
        self.target = str(target)

    def __reduce__(self):
        return (open, (self.target, "w"))


class _Runs:
    """Unpickling this runs a shell command that creates ``target``."""

    def __init__(self, target: Path):
        self.target = str(target)

    def __reduce__(self):
        return (os.system, (f"touch '{self.target}'",))


def _assert_refused(exc: BaseException, data_file: Path, refused: str, marker: Path) -> None:
    msg = str(exc)
    assert str(data_file) in msg and refused in msg, msg
    assert not marker.exists(), "the payload ran"


@pytest.fixture(scope="module")
def template(tmp_path_factory, hand_model) -> Path:
    root = tmp_path_factory.mktemp("safe") / "ds"
    fabricate_dataset(root, "train", range(3), size=64, original_ids=ORIGINAL, n_verts=hand_model.n_verts)
    return root


@pytest.fixture()
def ds_root(template, tmp_path) -> Path:
    return Path(shutil.copytree(template, tmp_path / "ds"))


def _object_dir(root: Path, index: int) -> Path:
    meta = safe_load(root / "train" / "meta" / f"{index:08d}.pkl")
    return root / Path(meta["obj_path"]).parent


# ---------------------------------------------------------------------------- the unpickler itself

def test_plain_data_loads_at_every_protocol_and_numpy_spelling():
    obj = {"a": np.arange(6, dtype=np.float32).reshape(2, 3), "s": np.float64(2.5), "i": np.int16(3),
           "set": {1, 2}, "fs": frozenset({3}), "b": b"\x00\xff", "ba": bytearray(b"x"), "c": 1j,
           "u": np.array(["lbs"]), "o": np.array([None, "x"], dtype=object), "n": None, "t": (1.0, [2])}
    for proto in range(pickle.HIGHEST_PROTOCOL + 1):
        out = safe_loads(pickle.dumps(obj, protocol=proto))
        assert out.keys() == obj.keys()
        assert all(type(out[k]) is type(obj[k]) for k in obj), proto
        for k, v in obj.items():  # every value, not only its type (pickle.loads is the oracle)
            if isinstance(v, np.ndarray):
                assert out[k].dtype == v.dtype and out[k].tolist() == v.tolist(), (proto, k)
            else:
                assert out[k] == v, (proto, k)
    # numpy 2 writes numpy._core.*; those pickles must read here too.
    old = pickle.dumps(np.arange(4.0), protocol=2)
    assert b"numpy.core.multiarray" in old
    np.testing.assert_array_equal(safe_loads(old.replace(b"numpy.core.", b"numpy._core.")), np.arange(4.0))


def test_refuses_every_other_callable(tmp_path):
    marker = tmp_path / "ran"
    for payload, name in ((_Opens(marker), OPEN), (_Runs(marker), SYSTEM)):
        with pytest.raises(UnsafePickleError) as e:
            safe_loads(pickle.dumps({"x": [payload]}, protocol=2), source="shared.pkl")
        assert e.value.refused == name and "shared.pkl" in str(e.value)
    assert not marker.exists()
    import codecs

    class _Codec:  # codecs.encode is allowed only for the latin1 round trip pickle itself writes
        def __reduce__(self):
            return (codecs.encode, ("payload", "rot13"))

    with pytest.raises(UnsafePickleError, match="_codecs.encode.*rot13"):
        safe_loads(pickle.dumps(_Codec(), protocol=2))
    f = tmp_path / "f.pkl"
    f.write_bytes(pickle.dumps(_Opens(marker)))
    with open(f, "rb") as fh, pytest.raises(UnsafePickleError, match=rf"{f}: refused to load {OPEN}"):
        safe_load(fh)  # a file object is named by its path too
    assert not marker.exists()


# ---------------------------------------------------------------------------- dataset files

def test_real_fabricated_datasets_load(ds_root):
    ds = ObManDataset(ds_root, "train", return_obj_mesh=True)
    assert len(ds) == 3
    for i in range(3):  # ours (protocol 2) and the original generator's (Python 2 str opcodes)
        s = ds[i]
        assert s["verts3d"].shape[1] == 3 and len(s["obj_points"]) > 0
    raw = (ds_root / "train" / "meta" / f"{ORIGINAL[0]:08d}.pkl").read_bytes()
    assert b"U\tcoords_2d" in raw  # really a SHORT_BINSTRING (Python 2) pickle


def test_meta_payload_refused_by_dataset(ds_root, tmp_path):
    marker = tmp_path / "ran"
    meta = ds_root / "train" / "meta" / "00000000.pkl"
    meta.write_bytes(pickle.dumps({**safe_load(meta), "payload": _Runs(marker)}, protocol=2))
    ds = ObManDataset(ds_root, "train")  # the crafted meta fails its own sample, nothing from it runs
    with pytest.raises(ObManSampleError) as e:
        ds[0]
    _assert_refused(e.value, meta, SYSTEM, marker)


def test_meta_payload_refused_by_verify(ds_root, tmp_path, capsys):
    from obman_gen.cli import main

    marker = tmp_path / "ran"
    meta = ds_root / "train" / "meta" / "00000002.pkl"
    meta.write_bytes(pickle.dumps({**safe_load(meta), "payload": _Runs(marker)}, protocol=2))
    assert main(["verify", str(ds_root)]) == 1
    out = capsys.readouterr().out
    bad = [line for line in out.splitlines() if "00000002.pkl" in line]
    assert bad and SYSTEM in bad[0], out
    assert "; 0 problems" not in out and not marker.exists()


def test_object_model_payload_refused_by_loader_and_verify(ds_root, tmp_path):
    marker = tmp_path / "ran"
    pkl = _object_dir(ds_root, 0) / "model_normalized.pkl"
    pkl.write_bytes(pickle.dumps({**safe_load(pkl), "payload": _Opens(marker)}, protocol=2))
    with pytest.raises(ObManSampleError) as e:
        ObManDataset(ds_root, "train", return_obj_mesh=True)[0]
    _assert_refused(e.value, pkl, OPEN, marker)
    problems = [p for p in verify_dataset(ds_root).problems if "model_normalized.pkl" in p]
    assert problems and str(pkl) in problems[0] and OPEN in problems[0], problems
    assert not marker.exists()


def test_surface_points_payload_refused(ds_root, tmp_path):
    marker = tmp_path / "ran"
    pkl = _object_dir(ds_root, 0) / "surface_points.pkl"
    assert pkl.is_file()
    pkl.write_bytes(pickle.dumps([safe_load(pkl), _Opens(marker)], protocol=2))
    with pytest.raises(ObManSampleError) as e:
        ObManDataset(ds_root, "train")[0]
    _assert_refused(e.value, pkl, OPEN, marker)


def test_hand_model_dir(ds_root, tmp_path, hand_model):
    marker = tmp_path / "ran"
    hdir = ds_root / "hand_model"
    hdir.mkdir(exist_ok=True)
    evil = hdir / "MANO_RIGHT.pkl"
    evil.write_bytes(pickle.dumps({"v_template": np.zeros((4, 3)), "f": _Runs(marker)}, protocol=2))
    with pytest.raises(MANOFileError) as e:
        ObManDataset(ds_root, "train", hand_model_dir=hdir)
    _assert_refused(e.value, evil, SYSTEM, marker)
    problems = [p for p in verify_dataset(ds_root).problems if "MANO_RIGHT.pkl" in p]
    assert problems and SYSTEM in problems[0] and not marker.exists()
    # The real thing: a dataset's copy of the embedded hand file.
    evil.unlink()
    from obman_gen.assets import embedded_hand_bytes

    (hdir / "EMBEDDED_RIGHT.pkl").write_bytes(embedded_hand_bytes("right"))
    ds = ObManDataset(ds_root, "train", hand_model_dir=hdir)
    np.testing.assert_array_equal(ds.hand_faces["right"].numpy(), np.asarray(hand_model.faces))


# ---------------------------------------------------------------------------- model files

def test_mano_pkl_payload_refused_real_release_format_loads(tmp_path):
    from fakes import fake_mano_model as _fake_model

    marker = tmp_path / "ran"
    fake = _fake_model()
    evil = tmp_path / "evil" / "MANO_RIGHT.pkl"
    evil.parent.mkdir()
    evil.write_bytes(pickle.dumps({**fake, "hands_mean": _Runs(marker)}, protocol=2))
    with pytest.raises(MANOFileError) as e:
        load_hand_model("right", mano_dir=evil.parent)
    _assert_refused(e.value, evil, SYSTEM, marker)
    # The chumpy stubs and scipy classes are the only extras, and only for model files:
    (tmp_path / "MANO_RIGHT.pkl").write_bytes(pickle_with_chumpy(fake))
    m = load_hand_model("right", mano_dir=tmp_path)
    np.testing.assert_allclose(m.v_template, fake["v_template"])
    with pytest.raises(UnsafePickleError, match="chumpy.ch.Ch"):
        safe_load(tmp_path / "MANO_RIGHT.pkl")


def test_smplh_payloads_never_run(tmp_path):
    pytest.importorskip("smplx")
    import scipy.sparse

    from obman_gen.body.smplh import SMPLHFileError, load_smplh
    from fakes import fake_smplh_model as _fake_smplh

    marker, fake, cache = tmp_path / "ran", _fake_smplh(), tmp_path / "cache"
    (tmp_path / "smplh").mkdir()
    evil = tmp_path / "smplh" / "SMPLH_MALE.pkl"
    evil.write_bytes(pickle.dumps({**fake, "weights": _Opens(marker)}, protocol=2))
    with pytest.raises(SMPLHFileError) as e:
        load_smplh(tmp_path, "male", cache_dir=cache)
    _assert_refused(e.value, evil, OPEN, marker)
    # An npz's object array is a pickle too (smplx opens npz files with allow_pickle=True): never read.
    np.savez(tmp_path / "smplh" / "SMPLH_FEMALE.npz", **fake, extra=np.array([_Opens(marker)], dtype=object))
    body = load_smplh(tmp_path, "female", cache_dir=cache)
    assert not marker.exists()
    np.testing.assert_allclose(body.pose(np.zeros((21, 3))).verts[0], fake["v_template"], atol=1e-6)
    # The release format (chumpy objects, sparse regressor) still loads.
    (tmp_path / "smplh" / "SMPLH_NEUTRAL.pkl").write_bytes(pickle_with_chumpy(
        {**fake, "J_regressor": scipy.sparse.csc_matrix(fake["J_regressor"])}, as_ch=("v_template", "weights")))
    body = load_smplh(tmp_path, "neutral", cache_dir=cache)
    np.testing.assert_allclose(body.pose(np.zeros((21, 3))).verts[0], fake["v_template"], atol=1e-6)


# ---------------------------------------------------------------------------- checkpoints

def test_checkpoint_payload_refused_real_checkpoint_loads(tmp_path, hand_model):
    from obman_gen.reference.model import HandObjectNet
    from obman_gen.reference.train import checkpoint_state, load_checkpoint_model

    marker = tmp_path / "ran"
    evil = tmp_path / "evil.pt"
    torch.save({"model": {}, "history": [_Opens(marker)]}, evil)
    with pytest.raises(ValueError) as e:
        load_checkpoint_model(evil, hand_model=hand_model)
    _assert_refused(e.value, evil, OPEN, marker)

    model = HandObjectNet(hand_model)
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    state = checkpoint_state(model, opt, 3, hand_model, contact_zones=[[1], [2]], contact_zones_source="tips",
                             train_stats={"n": np.int64(4), "obj_scale": np.float32(0.1)},
                             history={"epochs": [{"epoch": 3, "train": {"total": np.float64(1.5)}}], "steps": []},
                             run_config={"dataset_root": tmp_path, "loss_weights": {"contact": 10.0}})
    good = tmp_path / "last.pt"
    torch.save(state, good)
    net, ck = load_checkpoint_model(good, hand_model=hand_model)
    assert ck["epoch"] == 3 and ck["history"]["epochs"][0]["train"]["total"] == 1.5
    assert ck["run_config"]["dataset_root"] == str(tmp_path) and "optimizer" in ck
    for k, v in model.state_dict().items():
        assert torch.equal(net.state_dict()[k], v), k
