"""The command line's error type, in a module of its own so that every subcommand can raise it
without importing the dispatcher (which imports the subcommands)."""

from __future__ import annotations

__all__ = ["UserError"]


class UserError(Exception):
    """A mistake of the caller (bad file, bad option value): reported in one line, exit 2."""
