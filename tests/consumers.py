"""The consumers' own code bases, for the tests that run them unmodified on our data (obman_train,
the official obman reader, gSDF, AlignSDF, ihoi): CI cannot fetch them, so each test runs when an
environment variable points at a checkout and skips, saying how to get one, otherwise."""
from __future__ import annotations

import os
from pathlib import Path

import pytest


def consumer_checkout(env: str, repo: str, marker: str, tested_at: str, purpose: str) -> Path:
    """The checkout of github.com/``repo`` that ``env`` names (checked by a file it must hold,
    ``marker``), or a skip naming the variable, the clone command and the commit tested."""
    value = os.environ.get(env)
    if not value:
        pytest.skip(f"{env} is not set: point it at a checkout of github.com/{repo} (git clone "
                    f"https://github.com/{repo}; tested at {tested_at[:12]}){purpose}")
    path = Path(value).expanduser().resolve()
    if not (path / marker).is_file():
        pytest.fail(f"{env}={value}: no {marker} there; it must be a checkout of github.com/{repo}")
    return path


def consumer_python(env: str, how: str) -> str:
    """The interpreter with a consumer's dependencies that ``env`` names, or a skip saying ``how``."""
    py = os.environ.get(env)
    if not py:
        pytest.skip(f"{env} is not set: {how}")
    if not (Path(py).is_file() and os.access(py, os.X_OK)):
        pytest.fail(f"{env}={py}: not an executable")
    return py
