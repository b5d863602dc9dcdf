"""Axis labels from a record's column names: quantity and unit (``"u_V"`` -> ``"u (V)"``)."""

from __future__ import annotations

import re
from typing import Optional, Sequence

from ._arguments import as_text

__all__ = ["PRESET_UNITS", "axis_label", "column_labels", "amplitude_label", "label_unit"]

# a unit: atoms (an SI prefix and a unit symbol, with an optional power) joined by / * . or nothing
# ("uCcm2", "A/m", "m/s^2", "1/s"); case-sensitive, so "max" or "base" never read as units
_PREFIX = "[YZEPTGMkhdcmunpfa\u00b5\u03bc]?"
_SYMBOL = "(?:Hz|Pa|Wb|Oe|ohm|Ohm|rad|degC|deg|dB|mol|bar|psi|rpm|min|V|A|m|s|T|N|W|C|K|g|F|H|J|L|h)"
_ATOM = f"(?:{_PREFIX}{_SYMBOL}(?:\\^?-?\\d+)?|%|percent|ppm)"
_UNIT = re.compile(f"(?:1/)?{_ATOM}(?:[/*.]?{_ATOM})*")
# names that are a unit word: the quantity and its symbol
_WORDS = {
    "volt": ("voltage", "V"), "volts": ("voltage", "V"), "voltage": ("voltage", "V"),
    "amp": ("current", "A"), "amps": ("current", "A"), "ampere": ("current", "A"), "amperes": ("current", "A"),
    "second": ("time", "s"), "seconds": ("time", "s"), "sec": ("time", "s"), "secs": ("time", "s"),
    "hertz": ("frequency", "Hz"), "metre": ("position", "m"), "metres": ("position", "m"),
    "meter": ("position", "m"), "meters": ("position", "m"), "micron": ("position", "um"),
    "microns": ("position", "um"), "newton": ("force", "N"), "newtons": ("force", "N"),
    "tesla": ("flux density", "T"), "degrees": ("angle", "deg"), "percent": ("fraction", "%"),
}
# units of the preset plants (phaserkit.plants): (input, output)
PRESET_UNITS = {"sma": ("normalised drive", "mm"), "piezo": ("V", "um")}


def _split_name(name: str) -> tuple[str, Optional[str]]:
    """(quantity name, unit or None) of a column name."""
    s = name.strip()
    m = re.fullmatch(r"(.+?)\s*(?:\((.+)\)|\[(.+)\]|\{(.+)\})", s)  # "B (T)", "B[T]"
    if m:
        return m.group(1).strip(), next(g for g in m.groups()[1:] if g).strip()
    m = re.fullmatch(r"(.+?)\s+(?:/|in)\s+(\S+)", s)  # "B / T", "B in T"
    if m:
        return m.group(1), m.group(2)
    if "_" in s.strip("_"):
        head, _, tail = s.rpartition("_")
        if head and _UNIT.fullmatch(tail):  # "u_V", "y_um", "H_A/m", "t_in_s"
            return head, tail
    word = _WORDS.get(s.lower())
    if word is not None:
        return word[0], word[1]
    return s, None


def axis_label(name: Optional[str], *, unit: Optional[str] = None, quantity: Optional[str] = None) -> str:
    """An axis label from a column name: ``"u_V"`` -> ``"u (V)"``.

    Units are read from the conventions ``name_unit`` (``u_V``, ``y_um``, ``position_m``,
    ``H_A/m``), ``name (unit)``, ``name [unit]``, ``name / unit`` and unit words (``volts`` ->
    ``voltage (V)``). A name without a unit takes `unit` when given (a preset's units), else it is
    prefixed by `quantity` (``axis_label("u", quantity="input")`` -> ``"input u"``). No name at
    all gives the quantity (with `unit`).

    Examples
    --------
    >>> axis_label("y_um"), axis_label("B (T)"), axis_label("u", quantity="input")
    ('y (um)', 'B (T)', 'input u')
    """
    if name is not None and not isinstance(name, str):
        raise TypeError(f"name: expected a str or None, got {type(name).__name__}")
    if not name or not name.strip():
        base = quantity or "value"
        return f"{base} ({unit})" if unit else base
    bare, found = _split_name(name)
    if found is None:
        found = unit
    if found:
        return f"{bare} ({found})"
    return f"{quantity} {bare}" if quantity and quantity != bare else bare


def column_labels(columns: Sequence[str], units: Optional[tuple[Optional[str], Optional[str]]] = None) -> tuple[str, str]:
    """Axis labels ``(input, output)`` from a record's column names (:attr:`phaserkit.io.Record.columns`:
    ``(t, u, y)``, ``(u, y)`` or ``(t_u, u, t_y, y)``), with `units` (input, output) for names
    that carry none."""
    cols = [str(c) for c in columns] if columns is not None else []
    un, yn = {4: (1, 3), 3: (1, 2), 2: (0, 1)}.get(len(cols), (None, None))
    uu, yu = units if units is not None else (None, None)
    return (axis_label(cols[un] if un is not None else None, unit=uu, quantity="input u" if un is None else "input"),
            axis_label(cols[yn] if yn is not None else None, unit=yu, quantity="output y" if yn is None else "output"))


def amplitude_label(input_label: str) -> str:
    """The amplitude axis of an input labelled `input_label`: ``"u (V)"`` -> ``"u amplitude, half
    peak-to-peak (V)"``."""
    name, unit = label_unit(input_label)
    return f"{name} amplitude, half peak-to-peak" + (f" ({unit})" if unit else " (input units)")


def label_unit(label: str) -> tuple[str, Optional[str]]:
    """Split an axis label ``"y (um)"`` into ``("y", "um")`` (``(label, None)`` without a unit)."""
    m = re.fullmatch(r"(.*\S)\s*\(([^()]+)\)", as_text(label, "label").strip())
    return (m.group(1), m.group(2)) if m else (label, None)
