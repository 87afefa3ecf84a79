"""TOML reading on every supported Python: the standard library's ``tomllib`` (3.11+) or, on 3.10,
``tomli``, the same parser published on PyPI (a base dependency there)."""
from __future__ import annotations

import sys

if sys.version_info >= (3, 11):
    from tomllib import TOMLDecodeError, loads
else:
    from tomli import TOMLDecodeError, loads

__all__ = ["TOMLDecodeError", "loads"]
