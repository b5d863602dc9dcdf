"""Argument checks shared by the reporting modules: errors that name the argument."""

from __future__ import annotations

from typing import Any, Mapping

from .._validate import real

__all__ = ["as_mapping", "as_text", "as_pair"]


def as_mapping(m: Any, name: str, what: str) -> Mapping:
    """`m` when it is a mapping (of `what`), else a TypeError naming `name`."""
    if not isinstance(m, Mapping):
        raise TypeError(f"{name}: expected a mapping of {what}, got {type(m).__name__}")
    return m


def as_text(v: Any, name: str) -> str:
    """`v` when it is a str, else a TypeError naming `name`."""
    if not isinstance(v, str):
        raise TypeError(f"{name}: expected a str, got {type(v).__name__}")
    return v


def as_pair(v: Any, name: str, *, finite: bool = True) -> tuple:
    """A (first, second) pair; with `finite`, of finite real numbers."""
    if v is None or isinstance(v, (str, bytes, Mapping)) or not hasattr(v, "__len__"):
        raise TypeError(f"{name}: expected a pair (2 values), got {type(v).__name__}")
    if len(v) != 2:
        raise ValueError(f"{name}: expected a pair (2 values), got {len(v)} values")
    a, b = v[0], v[1]
    if finite:
        a, b = real(a, f"{name}[0]"), real(b, f"{name}[1]")
    return a, b
