"""Hand forward throughput (poses/s) at batch 1024, numpy and torch (CPU), embedded hand."""
from __future__ import annotations

import time

import torch

from obman_gen.hand import load_hand_model
from obman_gen.hand.torch_layer import ManoLayer
from obman_gen.seeding import derive_rng


def _rate(fn, batch: int, repeats: int = 5) -> float:
    fn()  # warm-up
    t0 = time.perf_counter()
    for _ in range(repeats):
        fn()
    return batch * repeats / (time.perf_counter() - t0)


def measure(batch: int = 1024, repeats: int = 5) -> dict:
    """Poses/s of the numpy forward (float64) and the torch layer (float32, float64) at one batch
    size, each timed over ``repeats`` forward passes after one warm-up (a couple of seconds in all)."""
    t0 = time.perf_counter()
    model = load_hand_model("right")
    load_s = time.perf_counter() - t0
    rng = derive_rng(0, "bench_hand")
    rot, pca = rng.normal(size=(batch, 3)), rng.normal(size=(batch, 30))
    betas = rng.normal(size=(batch, 10))
    res = {"batch": batch, "repeats": repeats, "n_verts": model.n_verts, "load_s": load_s,
           "numpy_float64": _rate(lambda: model.forward(global_rot=rot, pca=pca, betas=betas), batch, repeats)}
    torch.set_num_threads(max(1, torch.get_num_threads()))
    res["torch_threads"] = torch.get_num_threads()
    for dtype in (torch.float32, torch.float64):
        layer = ManoLayer(model, dtype=dtype)
        args = {k: torch.tensor(v, dtype=dtype) for k, v in dict(global_rot=rot, pca=pca, betas=betas).items()}
        with torch.no_grad():
            res[f"torch_{str(dtype).split('.')[-1]}"] = _rate(lambda: layer(**args), batch, repeats)
    return res


def main() -> None:
    r = measure()
    B = r["batch"]
    print(f"load embedded hand (cached after first build): {r['load_s']:.2f} s")
    for name in ("float32", "float64"):
        print(f"hand forward torch {name}: {r['torch_' + name]:,.0f} poses/s (batch {B}, {r['torch_threads']} threads)")
    print(f"hand forward numpy float64: {r['numpy_float64']:,.0f} poses/s (batch {B}, V={r['n_verts']})")


if __name__ == "__main__":
    main()
