"""Shared fixtures. The suite is hermetic: every cache goes to a session temporary folder,
never the user's (``OBMAN_GEN_CACHE``), and the hand is the shipped embedded one."""
from __future__ import annotations

import os
import shutil
import tempfile

import pytest

_CACHE = tempfile.mkdtemp(prefix="obman_gen_test_cache_")


def pytest_configure(config):
    # Set before any test module imports obman_gen, so no code path sees the user's cache.
    os.environ["OBMAN_GEN_CACHE"] = _CACHE


def pytest_unconfigure(config):
    shutil.rmtree(_CACHE, ignore_errors=True)


@pytest.fixture(scope="session")
def hand_model():
    from obman_gen.hand import load_hand_model

    return load_hand_model("right")


@pytest.fixture(scope="session")
def left_hand_model():
    from obman_gen.hand import load_hand_model

    return load_hand_model("left")
