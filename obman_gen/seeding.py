"""Deterministic random streams: ``(base_seed, stage, item, attempt) -> numpy Generator``.

Every random choice in obman-gen draws from a Generator made here, so a sample,
object or grasp gets the same content whatever process, shard or machine makes
it. Nothing in the project uses numpy's or Python's global random state.
"""
from __future__ import annotations

import hashlib

import numpy as np


def _key_words(value: int | str) -> list[int]:
    """Stable 32-bit words for an int or a string (strings via BLAKE2b, not ``hash``)."""
    if isinstance(value, (int, np.integer)):
        v = int(value)
        if v < 0:
            raise ValueError(f"seed components must be non-negative, got {v}")
        words = []
        while True:
            words.append(v & 0xFFFFFFFF)
            v >>= 32
            if not v:
                return words
    digest = hashlib.blake2b(str(value).encode("utf-8"), digest_size=16).digest()
    return [int.from_bytes(digest[i : i + 4], "little") for i in range(0, 16, 4)]


def seed_sequence(base_seed: int, stage: str, item: int | str = 0, attempt: int = 0) -> np.random.SeedSequence:
    """The SeedSequence for one (stage, item, attempt) under ``base_seed``."""
    entropy = _key_words(base_seed)
    spawn_key = tuple(
        [len(entropy)] + _key_words(stage) + [0xA5A5A5A5] + _key_words(item) + [0x5A5A5A5A] + _key_words(attempt)
    )
    return np.random.SeedSequence(entropy=entropy, spawn_key=spawn_key)


def derive_rng(base_seed: int, stage: str, item: int | str = 0, attempt: int = 0) -> np.random.Generator:
    """A fresh ``numpy.random.Generator`` for one unit of work.

    Args:
        base_seed: the run's single base seed (recorded in every output).
        stage: stage name, e.g. ``"objects"``, ``"grasps"``, ``"render"``.
        item: item id within the stage (object id string or sample index).
        attempt: retry counter, so a rejected attempt is replaced by a new, still
            deterministic draw.
    """
    return np.random.Generator(np.random.PCG64(seed_sequence(base_seed, stage, item, attempt)))


def derive_seed(base_seed: int, stage: str, item: int | str = 0, attempt: int = 0) -> int:
    """A 63-bit integer seed for libraries that take an int (recorded alongside outputs)."""
    return int(seed_sequence(base_seed, stage, item, attempt).generate_state(2, np.uint64)[0] >> np.uint64(1))
