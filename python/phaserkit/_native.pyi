# Stub of the native module phaserkit._native (hand-written; checked with mypy.stubtest).
# Each module's section is a separate block so that parallel edits merge cleanly.

from typing import Optional, Tuple

import numpy as np
import numpy.typing as npt

__version__: str

# ==== Plant (rust/py/src/plant.rs) ============================================================
class Plant:
    def __init__(
        self,
        fs: float,
        hysteresis: Optional[Preisach] = None,
        num: Optional[list[float]] = None,
        den: Optional[list[float]] = None,
        method: str = "bilinear",
        input_saturation: Optional[Tuple[float, float]] = None,
        input_deadband: Optional[Tuple[float, float]] = None,
        output_deadband: Optional[Tuple[float, float]] = None,
        output_saturation: Optional[Tuple[float, float]] = None,
    ) -> None: ...
    def process(
        self, u: npt.NDArray[np.float64], out: Optional[npt.NDArray[np.float64]] = None
    ) -> Optional[npt.NDArray[np.float64]]: ...
    def reset(self) -> None: ...
    def state(self) -> Tuple[npt.NDArray[np.float64], Optional[npt.NDArray[np.float64]]]: ...
    def hysteresis_snapshot(self) -> Optional[Preisach]: ...
    def set_state(
        self, linear: npt.NDArray[np.float64], hysteresis: Optional[npt.NDArray[np.float64]] = None
    ) -> None: ...
    def discrete_linear(
        self,
    ) -> Optional[
        Tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64], float]
    ]: ...
    @staticmethod
    def copy_hysteresis(p: Preisach) -> Preisach: ...
    @property
    def fs(self) -> float: ...
    @property
    def method(self) -> str: ...
    @property
    def order(self) -> int: ...
    @property
    def has_hysteresis(self) -> bool: ...

# ==== end Plant ===============================================================================
