"""The base class of errors a user can fix (a bad setting, a missing or damaged input file).

The command line prints such an error as one line and exits 2; any other exception is a
bug and keeps its traceback. Subclasses also derive from the builtin type they always had
(ValueError, FileNotFoundError, ...), so existing ``except`` clauses still catch them.
"""
from __future__ import annotations


class UserError(Exception):
    """An error in the user's settings or input files; the message names the key or file and the fix."""
