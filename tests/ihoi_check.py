"""Run with ihoi's interpreter (OBMAN_GEN_IHOI_PYTHON) by tests/test_export_ihoi.py.

Builds ihoi's own, unmodified dataset on an ``obman-gen export --format ihoi`` as its training code
does (``datasets.build_dataset(cfg, 'obman', 'sdf_img', split, is_train)`` with
``config.defaults.get_cfg_defaults()`` and ``DB.DIR`` = the export), iterates every sample in test
mode (``is_train=False``: no jitter) and in train mode (``--passes`` times: jittered ``hA``, bbox,
colours and fresh draws), and writes everything an item holds to one .npz (no pickles): arrays
stacked over samples (train values also over passes), each 12-vector pose (``nTh``, ``hTo``,
``cTh``: rot6d, translation, scale) also as the matrix ihoi's ``geom_utils.se3_to_matrix`` makes of
it (``<name>_mat``), strings as unicode arrays, each value's type and dtype as ``<name>.dtype``.
Prefixes: ``eval_`` (test mode), ``train_``. Also, per sample:

* ``hand_verts``, ``hand_joints``: ihoi's hand frame, ``ManopthWrapper()(None, hA, mode='inner')``
  on the cached ``hA`` (metres): the canonical hand its ``nTh`` and the cache's ``cTh`` refer to;
* ``rt_cTh``, ``rt_hA``, ``rt_cTo``: ihoi's own ``extract_rt_pose`` (the function its stale no-cache
  path would call) on the sample's meta values given in ``--meta`` (``pca_pose``, ``verts_3d``,
  ``affine_transform``), to compare with the cache the export wrote.

The CWD must hold ``externals/mano/MANO_RIGHT.pkl`` (ihoi's ``ManopthWrapper`` opens it relative to
the CWD); the test puts the dataset's own right hand model file there. Two environment shims, not
changes to ihoi: ``inspect.getargspec`` (chumpy 0.70, which manopth's loader imports, uses it; gone
in Python 3.11) and a ``torch._six`` stand-in (ihoi's ``nnutils/mesh_utils.py`` imports
``torch._six.string_classes``, removed in torch 2.0). It imports nothing from obman_gen, and of
tests/ only consumer_dump.py (numpy alone).

usage: python ihoi_check.py --ihoi CHECKOUT [--manopth CHECKOUT] --db EXPORT --split S
                            --meta META.npz --out OUT.npz [--num-points N] [--passes P]
"""
from __future__ import annotations

import argparse
import inspect
import os
import random
import sys
import time
import types

import numpy as np

from consumer_dump import Collector  # beside this script: sys.path[0]


def _shims() -> list[str]:
    """The environment shims (see the module docstring); returns which were applied."""
    applied = []
    if not hasattr(inspect, "getargspec"):
        inspect.getargspec = inspect.getfullargspec
        applied.append("inspect.getargspec")
    try:
        import torch._six  # noqa: F401
    except ImportError:
        sys.modules["torch._six"] = types.SimpleNamespace(string_classes=(str, bytes))
        applied.append("torch._six")
    return applied


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--ihoi", required=True)
    ap.add_argument("--manopth", default="")
    ap.add_argument("--db", required=True)
    ap.add_argument("--split", default="train")
    ap.add_argument("--meta", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--num-points", type=int, default=2000)
    ap.add_argument("--passes", type=int, default=2)
    args = ap.parse_args()

    shims = _shims()
    sys.path[:0] = [args.ihoi] + ([args.manopth] if args.manopth else [])
    if not os.path.isfile(os.path.join("externals", "mano", "MANO_RIGHT.pkl")):
        raise SystemExit(f"no externals/mano/MANO_RIGHT.pkl under the working directory {os.getcwd()}")
    import torch

    from config.defaults import get_cfg_defaults
    from datasets import build_dataset
    from nnutils import geom_utils
    from nnutils.hand_utils import extract_rt_pose

    random.seed(0)
    np.random.seed(0)
    torch.manual_seed(0)
    cfg = get_cfg_defaults()
    cfg.DB.DIR = args.db
    cfg.DB.NUM_POINTS = args.num_points
    cfg.MODEL.BATCH_SIZE = 2  # > 1: items without the pytorch3d mesh (which an npz cannot hold)
    col = Collector()
    t0 = time.perf_counter()
    n_items = 0
    ds = None
    for is_train, prefix, passes in ((False, "eval_", 1), (True, "train_", args.passes)):
        ds = build_dataset(cfg, "obman", "sdf_img", args.split, is_train=is_train)
        for _ in range(passes):
            for i in range(len(ds)):
                item = ds[i]
                for k in ("nTh", "hTo", "cTh"):
                    item[f"{k}_mat"] = geom_utils.se3_to_matrix(item[k][None])[0]
                col.add(prefix, item)
                n_items += 1
    # ihoi's hand frame for each cached hA, and its own pose extraction on the meta values
    meta = np.load(args.meta, allow_pickle=False)
    index = [str(x) for x in meta["index"]]
    assert index == list(ds.anno["index"]), (index, ds.anno["index"])
    wrapper = ds.hand_wrapper
    for i, k in enumerate(index):
        hA = torch.FloatTensor(np.asarray(ds.anno["hA"][i]))[None]
        verts, _, _, joints = wrapper(None, hA, mode="inner", return_mesh=False)
        m = {"pca_pose": meta["pca_pose"][i], "verts_3d": meta["verts_3d"][i],
             "affine_transform": meta["affine_transform"][i]}
        cTh, art, cTo = extract_rt_pose(m, wrapper)
        col.add("", {"hand_verts": verts[0], "hand_joints": joints[0], "rt_cTh": cTh[0], "rt_hA": art[0],
                     "rt_cTo": cTo[0], "cache_index": k, "cache_cad_index": ds.anno["cad_index"][i],
                     "cache_hA": np.asarray(ds.anno["hA"][i]), "cache_cTh": ds.anno["cTh"][i],
                     "cache_hTo": ds.anno["hTo"][i]})
    out = col.arrays()
    out["info_shims"] = np.array(",".join(shims))
    out["info_torch"] = np.array(torch.__version__)
    out["info_numpy"] = np.array(np.__version__)
    out["info_mesh_cache"] = np.array(os.path.isfile(os.path.join(args.db, "cache", f"obman_{args.split}_mesh.pkl")))
    out["info_cfg"] = np.array([cfg.DB.RADIUS, cfg.DB.JIT_ART, cfg.DB.NUM_POINTS], np.float64)
    np.savez(args.out, **out)
    print(f"ihoi_check: {n_items} items from {len(index)} samples in {time.perf_counter() - t0:.1f} s "
          f"(shims: {', '.join(shims) or 'none'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
