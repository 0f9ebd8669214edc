"""The error of a user mistake, shared by every command line (cosim and its unit tools)."""

from __future__ import annotations


class UserError(Exception):
    """A mistake in what the user asked for: printed as one line, exit status 2."""
