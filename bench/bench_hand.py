"""Hand forward throughput (poses/s) at batch 1024, numpy and torch (CPU), embedded hand."""
from __future__ import annotations

import time

import numpy as np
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


def main() -> None:
    t0 = time.perf_counter()
    model = load_hand_model("right")
    print(f"load embedded hand (cached after first build): {time.perf_counter() - t0:.2f} s")
    B = 1024
    rng = derive_rng(0, "bench_hand")
    rot, pca = rng.normal(size=(B, 3)), rng.normal(size=(B, 30))
    betas = rng.normal(size=(B, 10))
    np_rate = _rate(lambda: model.forward(global_rot=rot, pca=pca, betas=betas), B)
    torch.set_num_threads(max(1, torch.get_num_threads()))
    for dtype in (torch.float32, torch.float64):
        layer = ManoLayer(model, dtype=dtype)
        args = {k: torch.tensor(v, dtype=dtype) for k, v in dict(global_rot=rot, pca=pca, betas=betas).items()}
        with torch.no_grad():
            rate = _rate(lambda: layer(**args), B)
        print(f"hand forward torch {str(dtype).split('.')[-1]}: {rate:,.0f} poses/s (batch {B}, {torch.get_num_threads()} threads)")
    print(f"hand forward numpy float64: {np_rate:,.0f} poses/s (batch {B}, V={model.n_verts})")


if __name__ == "__main__":
    main()
