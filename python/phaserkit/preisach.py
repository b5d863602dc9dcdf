"""The Preisach hysteresis operator (INTERFACE SKETCH; completed by the foundation issue)."""

from __future__ import annotations

from typing import Any, Optional

import numpy as np

from . import _native
from ._validate import as_1d, out_buffer


class Preisach:
    """Streaming Preisach operator."""

    def __init__(self, native: Any) -> None:
        self._native = native

    @classmethod
    def from_relays(cls, alpha: Any, beta: Any, weight: Any) -> "Preisach":
        return cls(_native.Preisach.from_relays(as_1d(alpha, "alpha"), as_1d(beta, "beta"), as_1d(weight, "weight")))

    def process(self, u: Any, out: Optional[np.ndarray] = None) -> np.ndarray:
        x = as_1d(u, "u")
        buf = out_buffer(out, x.shape[0])
        r = self._native.process(x, buf)
        return buf if buf is not None else r

    def reset(self) -> None:
        self._native.reset()
