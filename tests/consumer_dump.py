"""What the consumer check scripts (sdf_consumer_check.py, ihoi_check.py) share: turning the values a
consumer's dataset returns into arrays for one .npz. Run under the consumers' interpreters, so it
imports numpy alone."""
from __future__ import annotations

import numpy as np


def as_array(v):
    """A returned value as a numpy array (tensors detached, str as unicode, None as NaN)."""
    if v is None:
        return np.array(np.nan)
    if hasattr(v, "detach"):
        return v.detach().cpu().numpy()
    if isinstance(v, str):
        return np.array(v)
    return np.asarray(v)


class Collector:
    """Values per name, stacked at the end; the dtype a name had (the same for every item)."""

    def __init__(self):
        self.values: dict[str, list] = {}
        self.types: dict[str, set] = {}

    def add(self, prefix: str, d: dict) -> None:
        for k, v in d.items():
            name = f"{prefix}{k}"
            a = as_array(v)
            kind = type(v).__name__ + ":" + str(getattr(v, "dtype", a.dtype))
            self.values.setdefault(name, []).append(a)
            self.types.setdefault(name, set()).add(kind)

    def arrays(self) -> dict[str, np.ndarray]:
        out = {}
        for name, vals in self.values.items():
            shapes = {v.shape for v in vals}
            if len(shapes) != 1:
                raise ValueError(f"{name}: shapes differ between items: {sorted(shapes)}")
            out[name] = np.stack(vals)
            out[f"{name}.dtype"] = np.array(" | ".join(sorted(self.types[name])))
        return out
