"""Type stubs of the private native module `phaserkit._native` (checked by mypy.stubtest)."""

from typing import Optional, Tuple, Union, final

from typing_extensions import Self

import numpy as np
import numpy.typing as npt

__all__ = [
    "__version__",
    "MAX_CAPACITY",
    "PORTABLE",
    "Preisach",
    "relay_basis",
    "relay_basis_rows",
    "nnls_gram",
    "lfilter_rows",
    "Plant",
    "SosFilter",
    "VariablePhaser",
    "HilbertPhaser",
    "PDPhaser",
    "LINEAR_MAX",
    "feedback_loop",
]

__version__: str
# most extrema a Preisach stack may hold (the core's preisach::MAX_CAPACITY)
MAX_CAPACITY: int
# built with the `portable` cargo feature (portable loops only, no flush-to-zero guard)
PORTABLE: bool
# the largest input magnitude the linear filters and phasers take (convert::LINEAR_MAX)
LINEAR_MAX: float

_F64 = npt.NDArray[np.float64]

# --- Preisach (rust/py/src/preisach.rs) ------------------------------------------------------
@final
class Preisach:
    @staticmethod
    def from_relays(alpha: _F64, beta: _F64, weight: _F64) -> Preisach: ...
    @staticmethod
    def from_density(weights: _F64, u_min: float, u_max: float, reversible: Optional[_F64] = None) -> Preisach: ...
    def set_initial(self, kind: str, points: Optional[_F64] = None, steps: Optional[int] = None) -> None: ...
    def set_capacity(self, capacity: int) -> None: ...
    def set_chatter_tol(self, tol: float) -> None: ...
    def process(self, u: _F64, out: Optional[_F64] = None) -> _F64: ...
    def step(self, u: float) -> float: ...
    def process_sample(self, u: float) -> float: ...
    def reset(self) -> None: ...
    def output(self) -> float: ...
    def total_weight(self) -> float: ...
    def input_range(self) -> Tuple[float, float]: ...
    def capacity(self) -> int: ...
    def chatter_tol(self) -> float: ...
    def grid_size(self) -> Optional[int]: ...
    def memory(self) -> _F64: ...
    def initial_memory(self) -> _F64: ...
    def state(self) -> _F64: ...
    def set_state(self, points: _F64) -> None: ...
    def copy(self) -> Preisach: ...

def relay_basis(
    u: _F64,
    n: int,
    u_min: float,
    u_max: float,
    kind: str = "negative",
    points: Optional[_F64] = None,
    steps: Optional[int] = None,
) -> npt.NDArray[np.float64]: ...
def relay_basis_rows(
    u: _F64,
    n: int,
    u_min: float,
    u_max: float,
    rows: npt.NDArray[np.int64],
    sos: Optional[npt.NDArray[np.float64]] = None,
    kind: str = "negative",
    points: Optional[_F64] = None,
    steps: Optional[int] = None,
) -> npt.NDArray[np.float64]: ...
def nnls_gram(
    h: npt.NDArray[np.float64],
    b: _F64,
    x0: Optional[_F64] = None,
    maxiter: int = 0,
) -> Optional[npt.NDArray[np.float64]]: ...

# --- row filter (rust/py/src/lfilter.rs): scipy.signal.lfilter's arithmetic, rows side by side ---
def lfilter_rows(
    b: _F64,
    a: _F64,
    x: npt.NDArray[np.float64],
    zi: Optional[npt.NDArray[np.float64]] = None,
) -> npt.NDArray[np.float64]: ...


# --- Plant (rust/py/src/plant.rs) -----------------------------------------------------------
@final
class Plant:
    def __new__(
        cls,
        fs: float,
        hysteresis: Optional[Preisach] = None,
        num: Optional[list[float]] = None,
        den: Optional[list[float]] = None,
        method: str = "bilinear",
        input_saturation: Optional[Tuple[float, float]] = None,
        input_deadband: Optional[Tuple[float, float]] = None,
        output_deadband: Optional[Tuple[float, float]] = None,
        output_saturation: Optional[Tuple[float, float]] = None,
    ) -> Plant: ...
    def process(
        self, u: npt.NDArray[np.float64], out: Optional[npt.NDArray[np.float64]] = None
    ) -> Optional[npt.NDArray[np.float64]]: ...
    def process_sample(self, u: float) -> float: ...
    def reset(self) -> None: ...
    def copy(self) -> Plant: ...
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

# --- filters (rust/py/src/filters.rs; their streaming verbs from rust/py/src/streaming.rs) ---
# Flat float64 arrays in and out; the classes of phaserkit.filters do the shaping and checks.

@final
class SosFilter:
    def __new__(cls, sos: npt.NDArray[np.float64]) -> "SosFilter": ...
    def process(
        self, x: npt.NDArray[np.float64], out: Optional[npt.NDArray[np.float64]] = None
    ) -> Optional[npt.NDArray[np.float64]]: ...
    def process_sample(self, x: float) -> float: ...
    def reset(self) -> None: ...
    def copy(self) -> Self: ...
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
    def copy(self) -> Self: ...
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
    def copy(self) -> Self: ...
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
    def copy(self) -> Self: ...
    def state(self) -> npt.NDArray[np.float64]: ...
    def set_state(self, s: npt.NDArray[np.float64]) -> None: ...
    def weights(self, phi_deg: float) -> Tuple[float, float]: ...
    @property
    def amplitude(self) -> float: ...


# --- the feedback loop (rust/py/src/closedloop.rs) -------------------------------------------
_Processor = Union[SosFilter, VariablePhaser, HilbertPhaser, PDPhaser, Plant, Preisach]

def feedback_loop(
    plant: _Processor,
    compensator: Optional[_Processor],
    loop_filter: Optional[_Processor],
    reference: _F64,
    target: _F64,
    *,
    gain: float,
    bias: float,
    feedforward: bool,
    inside: bool,
    lo: float,
    hi: float,
    bound: float,
) -> Tuple[_F64, _F64, _F64, int]: ...
