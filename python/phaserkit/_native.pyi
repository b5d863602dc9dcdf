# Stub of the private native module phaserkit._native (hand-written; checked with mypy.stubtest).
# Each module's engineer keeps a separate block below.

from typing import Optional, Tuple, final

import numpy as np
import numpy.typing as npt

__version__: str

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
