"""Run with the SDF consumers' interpreter (OBMAN_GEN_SDF_PYTHON) by tests/test_sdf_consumers.py.

Constructs the consumer's own, unmodified dataset classes on a copy of its checkout where the test
has placed an ``obman-gen export`` (docs/dataset_format.md, "Exports"), exactly as their training
code does, iterates every sample in train and test mode, and writes everything the classes return
to one .npz (no pickles): arrays stacked over samples (train values also over passes), strings as
unicode arrays, each value's dtype as ``<name>.dtype``. The comparisons with our dataset happen back
in the main environment. It imports nothing from obman_gen, and of tests/ only consumer_dump.py (numpy alone).

    gsdf:     zerchen/gSDF  ``datasets.sdf_dataset.SDFDataset(obman(<stage>_<tag>), cfg, mode)``,
              cfg as gSDF's config.py defaults with the shipped experiments' recon_scale 7.0, file
              mode; then ``obman._evaluate`` of every test sample against the predictions in
              ``--eval-dir`` (optional).
    alignsdf: zerchen/AlignSDF  ``utils.data.SDFSamples('data', split, SamplesPerScene, ...)`` with
              the shipped experiments/obman/30k_1e2d_mlp5.json (file mode: ``use_lmdb=False``), and
              ``utils.data.ImagesInput(filenames, specs, 'obman')`` (its reconstruction input).

usage: python sdf_consumer_check.py gsdf     --root GSDF_COPY --tag TAG --out OUT.npz [--passes N] [--eval-dir D]
       python sdf_consumer_check.py alignsdf --root ALIGNSDF_COPY --train-split S.json --test-input I.json
                                             --out OUT.npz [--passes N]
"""
from __future__ import annotations

import argparse
import json
import os
import random
import sys
import time
import types

import numpy as np

from consumer_dump import Collector  # beside this script: sys.path[0]


def _seed(seed: int) -> None:
    import torch

    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def run_gsdf(args) -> dict[str, np.ndarray]:
    G = os.path.abspath(args.root)
    # what tools/_init_paths.py and the playgrounds' config.py put on sys.path
    sys.path[:0] = [G, os.path.join(G, "common"), os.path.join(G, "datasets"), os.path.join(G, "datasets", "obman")]
    from datasets.sdf_dataset import SDFDataset
    from obman import obman

    # gSDF's config.py defaults (use_lmdb False, both branches, 256x256, no INRIA backgrounds,
    # 2000 points, clamp 0.05) with recon_scale 7.0 of every shipped experiments/*.yaml
    cfg = types.SimpleNamespace(use_lmdb=False, hand_branch=True, obj_branch=True, image_size=(256, 256),
                                use_inria_aug=False, num_sample_points=2000, recon_scale=7.0, clamp_dist=0.05)
    col = Collector()
    out: dict[str, np.ndarray] = {"cfg.recon_scale": np.array(cfg.recon_scale), "cfg.clamp_dist": np.array(cfg.clamp_dist),
                                  "cfg.num_sample_points": np.array(cfg.num_sample_points)}
    _seed(args.seed)
    for mode in ("train", "test"):
        db = obman(f"{mode}_{args.tag}")
        ds = SDFDataset(db, cfg, mode=mode)
        out[f"{mode}.len"] = np.array(len(ds))
        for s in db.data:  # what gSDF parsed from our annotations
            col.add(f"{mode}.db.", {k: v for k, v in s.items() if k not in ("video_mask",)})
            col.add(f"{mode}.db.", {"img_exists": os.path.isfile(s["img_path"]),
                                    "sdf_hand_exists": os.path.isfile(s["sdf_hand_path"]),
                                    "sdf_obj_exists": os.path.isfile(s["sdf_obj_path"]),
                                    "mesh_hand_exists": os.path.isfile(s["mesh_hand_path"]),
                                    "mesh_obj_exists": os.path.isfile(s["mesh_obj_path"])})
        passes = args.passes if mode == "train" else 1
        for p in range(passes):
            for i in range(len(ds)):
                item = ds[i]
                if mode == "train":
                    inp, lab, meta = item
                    col.add("train.label.", lab)
                    col.add("train.meta.", meta)
                    col.add("train.input.", {"img_shape": np.array(inp["img"].shape), "img_dtype": str(inp["img"].dtype)})
                else:
                    inp, meta = item
                    col.add("test.input.", inp)
                    col.add("test.meta.", meta)
        if mode == "test" and args.eval_dir:
            for i in range(len(db.data)):
                err = db._evaluate(args.eval_dir, i)
                col.add("test.eval.", {k: (np.nan if v is None else v) for k, v in err.items()})
    out.update(col.arrays())
    return out


def run_alignsdf(args) -> dict[str, np.ndarray]:
    os.chdir(args.root)  # its LMDB and test paths are relative to the working directory
    sys.path.insert(0, ".")
    import utils

    specs = json.load(open("experiments/obman/30k_1e2d_mlp5.json"))
    with open(args.train_split) as f:  # as train.py reads specs["TrainSplit"]
        train_split = json.load(f)
    col = Collector()
    out: dict[str, np.ndarray] = {"specs.SdfScaleFactor": np.array(specs["SdfScaleFactor"]),
                                  "specs.ClampingDistance": np.array(specs["ClampingDistance"]),
                                  "specs.SamplesPerScene": np.array(specs["SamplesPerScene"]),
                                  "train.keys": np.array(list(train_split["train"]))}
    _seed(args.seed)
    ds = utils.data.SDFSamples("data", train_split, specs["SamplesPerScene"], dataset_name="obman",
                               image_source=specs["ImageSource"], image_size=tuple(specs["ImageSize"]),
                               sdf_scale_factor=specs["SdfScaleFactor"], clamp=specs["ClampingDistance"],
                               model_type=specs["ModelType"], filter_dist=True, use_lmdb=False)
    out["train.len"] = np.array(len(ds))
    for p in range(args.passes):
        for i in range(len(ds)):
            inp, lab, meta = ds[i]
            col.add("train.label.", lab)
            col.add("train.meta.", meta)
            col.add("train.input.", {"img_shape": np.array(inp["img"].shape)})
    with open(args.test_input) as f:  # as reconstruct.py reads its input list
        filenames = json.load(f)["filenames"]
    out["test.filenames"] = np.array(filenames)
    test = utils.data.ImagesInput(filenames, specs=specs, task="obman")
    out["test.len"] = np.array(len(test))
    for i in range(len(test)):
        inp, meta = test[i]
        col.add("test.input.", inp)
        col.add("test.meta.", meta)
    out.update(col.arrays())
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("consumer", choices=("gsdf", "alignsdf"))
    ap.add_argument("--root", required=True, help="the consumer's checkout copy, the export placed in it")
    ap.add_argument("--out", required=True)
    ap.add_argument("--passes", type=int, default=1, help="train: iterations over the dataset (fresh draws each)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--tag", default="all", help="gsdf: splits/<stage>_<tag>.json")
    ap.add_argument("--eval-dir", default="", help="gsdf: predictions for obman._evaluate (sdf_mesh/, hand_pose/, obj_pose/)")
    ap.add_argument("--train-split", default="", help="alignsdf: the TrainSplit JSON")
    ap.add_argument("--test-input", default="", help="alignsdf: the reconstruction input JSON")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    import numpy
    import torch

    arrays = run_gsdf(args) if args.consumer == "gsdf" else run_alignsdf(args)
    arrays["env.python"] = np.array(sys.version.split()[0])
    arrays["env.numpy"] = np.array(numpy.__version__)
    arrays["env.torch"] = np.array(torch.__version__)
    arrays["env.seconds"] = np.array(time.perf_counter() - t0)
    np.savez(args.out, **arrays)
    print(json.dumps({"consumer": args.consumer, "arrays": len(arrays), "seconds": round(time.perf_counter() - t0, 2)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
