"""The readable text of the design reports (their ``__str__``).

Private to :mod:`phaserkit.design`.
"""

from __future__ import annotations

from typing import Sequence, Tuple

__all__ = ["text_table", "short_number"]


def text_table(title: str, rows: Sequence[Tuple[str, str]], notes: Sequence[str] = ()) -> str:
    """A report's readable form: a title line, then "name   value" lines aligned, then notes."""
    w = max((len(k) for k, _ in rows), default=0)
    return "\n".join([title, *(f"  {k:<{w}}  {v}" for k, v in rows), *(f"  {n}" for n in notes)])


def short_number(v: float, digits: int = 4) -> str:
    """`v` with `digits` significant digits; rounding noise of a nil value (|v| < 1e-12) reads 0."""
    v = float(v)
    return "0" if v != 0 and abs(v) < 1e-12 else f"{v:.{digits}g}"
