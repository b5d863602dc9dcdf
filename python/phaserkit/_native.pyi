# Stub of the private native module phaserkit._native (hand-written; checked with mypy.stubtest).
# Each module's engineer keeps a separate block below.

from typing import Optional, Tuple, final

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
    def set_state(
        self, linear: npt.NDArray[np.float64], hysteresis: Optional[npt.NDArray[np.float64]] = None
    ) -> None: ...
    def discrete_linear(
        self,
    ) -> Optional[
        Tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64], float]
    ]: ...
    @property
    def fs(self) -> float: ...
    @property
    def method(self) -> str: ...
    @property
    def order(self) -> int: ...
    @property
    def has_hysteresis(self) -> bool: ...

# ==== end Plant ===============================================================================

# --- filters (rust/py/src/filters.rs) -------------------------------------------------------
# Flat float64 arrays in and out; the classes of phaserkit.filters do the shaping and checks.

@final
class SosFilter:
    def __new__(cls, sos: npt.NDArray[np.float64]) -> "SosFilter": ...
    def process(
        self, x: npt.NDArray[np.float64], out: Optional[npt.NDArray[np.float64]] = None
    ) -> Optional[npt.NDArray[np.float64]]: ...
    def process_sample(self, x: float) -> float: ...
    def reset(self) -> None: ...
    def state(self) -> npt.NDArray[np.float64]: ...
    def set_state(self, s: npt.NDArray[np.float64]) -> None: ...
    def sos(self) -> npt.NDArray[np.float64]: ...
    @property
    def n_sections(self) -> int: ...

@final
class VariablePhaser:
    def __new__(
        cls,
        amplitudes: npt.NDArray[np.float64],
        table: npt.NDArray[np.float64],
        n_sections: int,
        interp: str,
        poly_degree: int,
        estimator: str,
        fs: Optional[float],
        attack_s: float,
        release_s: float,
        hysteresis: float,
        initial_amplitude: float,
        structure: str,
    ) -> "VariablePhaser": ...
    def process(
        self, x: npt.NDArray[np.float64], out: Optional[npt.NDArray[np.float64]] = None
    ) -> Optional[npt.NDArray[np.float64]]: ...
    def process_sample(self, x: float) -> float: ...
    def reset(self) -> None: ...
    def state(self) -> npt.NDArray[np.float64]: ...
    def set_state(self, s: npt.NDArray[np.float64]) -> None: ...
    def design(self, j: int) -> npt.NDArray[np.float64]: ...
    @property
    def amplitude(self) -> float: ...

@final
class HilbertPhaser:
    def __new__(
        cls,
        window: npt.NDArray[np.float64],
        amplitudes: npt.NDArray[np.float64],
        phi_deg: npt.NDArray[np.float64],
        estimator: Optional[str],
        fs: Optional[float],
        attack_s: float,
        release_s: float,
        hysteresis: float,
        initial_amplitude: float,
    ) -> "HilbertPhaser": ...
    def process(
        self, x: npt.NDArray[np.float64], out: Optional[npt.NDArray[np.float64]] = None
    ) -> Optional[npt.NDArray[np.float64]]: ...
    def process_sample(self, x: float) -> float: ...
    def reset(self) -> None: ...
    def state(self) -> npt.NDArray[np.float64]: ...
    def set_state(self, s: npt.NDArray[np.float64]) -> None: ...
    def quadrature_taps(self) -> npt.NDArray[np.float64]: ...
    @property
    def amplitude(self) -> float: ...
    @property
    def delay(self) -> int: ...

@final
class PDPhaser:
    def __new__(
        cls,
        f0_hz: float,
        fs: float,
        rolloff_hz: float,
        exact: bool,
        amplitudes: npt.NDArray[np.float64],
        phi_deg: npt.NDArray[np.float64],
        estimator: Optional[str],
        attack_s: float,
        release_s: float,
        hysteresis: float,
        initial_amplitude: float,
    ) -> "PDPhaser": ...
    def process(
        self, x: npt.NDArray[np.float64], out: Optional[npt.NDArray[np.float64]] = None
    ) -> Optional[npt.NDArray[np.float64]]: ...
    def process_sample(self, x: float) -> float: ...
    def reset(self) -> None: ...
    def state(self) -> npt.NDArray[np.float64]: ...
    def set_state(self, s: npt.NDArray[np.float64]) -> None: ...
    def weights(self, phi_deg: float) -> Tuple[float, float]: ...
    @property
    def amplitude(self) -> float: ...

# --- end filters -----------------------------------------------------------------------------
