"""Shared fixtures: the embedded hand is built once per machine (cached) and loaded once per session."""
from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def hand_model():
    from obman_gen.hand import load_hand_model

    return load_hand_model("right")


@pytest.fixture(scope="session")
def left_hand_model():
    from obman_gen.hand import load_hand_model

    return load_hand_model("left")
