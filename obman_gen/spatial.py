"""KD-tree ball queries as flat index pairs (numpy arrays, not scipy's lists of lists)."""
from __future__ import annotations

import itertools

import numpy as np
from scipy.spatial import cKDTree


def ball_pairs(tree: cKDTree, centres: np.ndarray, radius: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(centre, item) index pairs, each (K,) int64: the tree's items within ``radius`` (a scalar or
    (C,) per centre; inclusive, as scipy's) of each of ``centres`` (C,3); centre-major, items in no
    particular order within a centre."""
    hits = tree.query_ball_point(centres, radius, workers=1, return_sorted=False)
    counts = np.fromiter(map(len, hits), np.int64, len(hits))
    ci = np.repeat(np.arange(len(hits)), counts)
    ti = np.fromiter(itertools.chain.from_iterable(hits), np.int64, int(counts.sum()))
    return ci, ti
