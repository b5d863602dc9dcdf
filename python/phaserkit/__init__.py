"""phaserkit: hysteresis reduction by phase control.

Simulate transducers with hysteresis (a Preisach operator in parallel with a linear filter),
identify their amplitude-dependent phase lag from measured data, design phasers (unit-gain
operators that shift a periodic signal by a constant angle) to cancel it, prove the compensation
with loop measures, and run the filters in a control loop.

Reference: J. M. Cruz-Hernandez and V. Hayward, "Phase Control Approach to Hysteresis Reduction",
IEEE Trans. Control Systems Technology 9(1), 2001.

Conventions: frequencies in Hz; continuous transfer functions in s with s in rad/s; phases in
radians in returned objects (names ending in ``_deg`` are degrees); a positive phase is a lead;
amplitude is half of peak-to-peak; second-order sections in scipy's (n, 6) layout.

Names are imported lazily so that ``import phaserkit`` stays cheap (no scipy, no matplotlib).
"""

from __future__ import annotations

# Nothing is imported at the top (not even typing): `import phaserkit.cli` runs this file before
# the command line takes over Ctrl-C, and the less it does the smaller that window.
TYPE_CHECKING = False
if TYPE_CHECKING:
    from typing import Any

__version__ = "0.1.0"

# public name -> module that defines it
_CLASSES = {
    "Preisach": "phaserkit.preisach",
    "InversePreisach": "phaserkit.preisach",
    "Plant": "phaserkit.plant",
    "SosFilter": "phaserkit.filters",
    "VariablePhaser": "phaserkit.filters",
    "HilbertPhaser": "phaserkit.filters",
    "PDPhaser": "phaserkit.filters",
}
_MODULES = (
    "plants",
    "filters",
    "design",
    "excite",
    "identify",
    "io",
    "measures",
    "closedloop",
    "evaluation",
    "model",
    "plots",
    "procedure",
    "report",
)

__all__ = sorted([*_CLASSES, *_MODULES, "__version__"])


def __getattr__(name: str) -> Any:
    import importlib

    if name in _CLASSES:
        value = getattr(importlib.import_module(_CLASSES[name]), name)
    elif name in _MODULES:
        value = importlib.import_module(f"phaserkit.{name}")
    else:
        raise AttributeError(f"module 'phaserkit' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__
