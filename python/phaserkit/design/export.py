"""Design files and code: versioned JSON of every design, and a C99 header for a controller.

:func:`to_json` / :func:`from_json` (and :func:`save` / :func:`load` on files) round-trip a
:class:`~phaserkit.design.Phaser`, :class:`~phaserkit.design.VariableDesign`,
:class:`~phaserkit.design.HilbertDesign` or :class:`~phaserkit.design.PDDesign` exactly (format
:data:`FORMAT`, version :data:`FORMAT_VERSION`); :func:`c_header` writes the sections of a lead
or variable phaser with a step function.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Union

import numpy as np

from .. import _atomic
from .. import _validate as V
from ._arguments import check_amplitudes_phis as _amplitudes_phis
from ._arguments import check_band as _band
from ._arguments import check_estimator as _estimator_name
from ._arguments import check_interp as _interp_name
from ._arguments import check_method as _method
from ._arguments import check_order as _order
from ._response import read_only as _ro
from .hilbert import HilbertDesign, hilbert_phaser
from .lead import Phaser
from .pd import PDDesign, pd_phaser
from .variable import VariableDesign

__all__ = ["FORMAT", "FORMAT_VERSION", "to_json", "from_json", "save", "load", "c_header"]

#: The ``format`` field of a design file.
FORMAT = "phaserkit.design"
#: The ``version`` field this phaserkit writes and reads.
FORMAT_VERSION = 1


# ---------------------------------------------------------------------------------------------
# JSON design files


def _roots_out(r: np.ndarray) -> list:
    r = np.asarray(r)
    return [[float(v.real), float(v.imag)] for v in r.astype(complex)]


def _field(d: Any, key: str, where: str) -> Any:
    """d[key] of a design file's object, or ValueError naming the missing field."""
    if not isinstance(d, dict):
        raise ValueError(f"{where}: expected a JSON object with the design's fields, got {type(d).__name__}")
    if key not in d:
        raise ValueError(f"{where}.{key}: missing from the design file (fields present: {', '.join(map(repr, d)) or 'none'})")
    return d[key]


def _text_field(d: Any, key: str, where: str) -> str:
    v = _field(d, key, where)
    if not isinstance(v, str):
        raise TypeError(f"{where}.{key}: expected a string, got {type(v).__name__}")
    return v


def _roots_in(v: Any, name: str) -> np.ndarray:
    if not isinstance(v, list) or not all(isinstance(r, list) and len(r) == 2 for r in v):
        raise ValueError(f"{name}: expected a list of [real, imag] pairs, got {json.dumps(v)[:80]}")
    a = np.zeros((len(v), 2))
    for i, (re, im) in enumerate(v):
        a[i] = V.real(re, f"{name}[{i}][0]"), V.real(im, f"{name}[{i}][1]")
    r = a[:, 0] + 1j * a[:, 1]
    return r.real.copy() if np.all(a[:, 1] == 0) else r


def _lead_dict(p: Phaser) -> dict:
    return {"phi_deg": p.phi_deg, "band_hz": list(p.band_hz), "method": p.method, "gain": p.gain,
            "zeros": _roots_out(p.zeros), "poles": _roots_out(p.poles)}


def _lead_from(d: Any, where: str = "text") -> Phaser:
    def f(k: str) -> Any:
        return _field(d, k, where)

    return Phaser(V.real(f("phi_deg"), f"{where}.phi_deg"), _band(f("band_hz"), f"{where}.band_hz"),
                  _roots_in(f("zeros"), f"{where}.zeros"), _roots_in(f("poles"), f"{where}.poles"),
                  V.real(f("gain"), f"{where}.gain"), _text_field(d, "method", where))


def to_json(design: Any) -> str:
    """A versioned JSON text of a design; :func:`from_json` gives back an equal object.

    Floats are written with 17 significant digits (Python's repr), so roots round-trip exactly.

    Example
    -------
    >>> from phaserkit.design import lead_phaser
    >>> ph = lead_phaser(38.0, (0.01, 0.1))
    >>> from_json(to_json(ph)) == ph
    True
    """
    head = {"format": FORMAT, "version": FORMAT_VERSION}
    if isinstance(design, Phaser):
        body = {"kind": "lead", **_lead_dict(design)}
    elif isinstance(design, VariableDesign):
        body = {"kind": "variable", "amplitudes": design.amplitudes.tolist(), "phi_deg": design.phi_deg.tolist(),
                "band_hz": list(design.band_hz), "order": design.order, "method": design.method,
                "estimator": design.estimator, "interp": design.interp,
                "designs": [_lead_dict(p) for p in design.designs]}
    elif isinstance(design, HilbertDesign):
        body = {"kind": "hilbert", "phi_deg": design.phi_deg, "numtaps": design.numtaps, "window": design.window}
    elif isinstance(design, PDDesign):
        body = {"kind": "pd", "phi_deg": design.phi_deg, "f0_hz": design.f0_hz, "rolloff_hz": design.rolloff_hz}
    else:
        raise TypeError(f"design: expected a Phaser, VariableDesign, HilbertDesign or PDDesign, got {type(design).__name__}")
    return json.dumps({**head, **body}, indent=1)


def from_json(text: str) -> Any:
    """Read a design written by :func:`to_json` (checks the format name and version)."""
    if not isinstance(text, (str, bytes, bytearray)):
        raise TypeError(f"text: expected the JSON text of a design (str), got {type(text).__name__}")
    try:
        d = json.loads(text)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"text: not a JSON design file ({exc})") from None
    except RecursionError:  # arrays or objects nested thousands deep: no design file is
        raise ValueError("text: not a JSON design file (nested too deeply to read)") from None
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise ValueError(f"text: not a {FORMAT} file (format field {d.get('format') if isinstance(d, dict) else None!r})")
    if d.get("version") != FORMAT_VERSION:
        raise ValueError(f"version: this phaserkit reads design files of version {FORMAT_VERSION}, got {d.get('version')!r}")
    kind = d.get("kind")
    if kind == "lead":
        return _lead_from(d)
    if kind == "variable":
        amps, phis = _amplitudes_phis(_field(d, "amplitudes", "text"), _field(d, "phi_deg", "text"))
        band = _band(_field(d, "band_hz", "text"), "text.band_hz")
        order = _order(_field(d, "order", "text"))
        method = _method(_field(d, "method", "text"))
        estimator = _estimator_name(_field(d, "estimator", "text"))
        interp = _interp_name(_field(d, "interp", "text"))
        items = _field(d, "designs", "text")
        if not isinstance(items, list) or len(items) != len(amps):
            got = f"{len(items)} designs" if isinstance(items, list) else type(items).__name__
            raise ValueError(f"text.designs: expected a list of {len(amps)} designs (one per amplitude), got {got}")
        designs = tuple(_lead_from(p, f"text.designs[{j}]") for j, p in enumerate(items))
        for j, p in enumerate(designs):
            if p.order != order:
                raise ValueError(f"text.designs[{j}]: has {p.order} poles, the file's order is {order}")
        return VariableDesign(_ro(amps), _ro(phis), band, order, method, estimator, interp, designs)
    if kind == "hilbert":
        w = _field(d, "window", "text")
        return hilbert_phaser(_field(d, "phi_deg", "text"), _field(d, "numtaps", "text"), window=tuple(w) if isinstance(w, list) else w)
    if kind == "pd":
        return pd_phaser(_field(d, "phi_deg", "text"), _field(d, "f0_hz", "text"), rolloff_hz=d.get("rolloff_hz"))
    raise ValueError(f"kind: unknown design kind {kind!r} (lead, variable, hilbert, pd)")


def save(design: Any, path: Union[str, Path]) -> None:
    """Write :func:`to_json` of `design` to `path` (whole: an interrupted write leaves the earlier
    file, see :mod:`phaserkit._atomic`)."""
    _atomic.write_text(path, to_json(design) + "\n")


def load(path: Union[str, Path]) -> Any:
    """Read a design file written by :func:`save`."""
    return from_json(Path(path).read_text(encoding="utf-8"))


# ---------------------------------------------------------------------------------------------
# C header for an embedded controller


def _c_num(v: float) -> str:
    s = repr(float(v))
    return s if ("e" in s or "." in s or "inf" in s or "nan" in s) else s + ".0"


def _c_rows(sos: np.ndarray, indent: str) -> str:
    return ",\n".join(indent + "{" + ", ".join(_c_num(v) for v in row) + "}" for row in sos)


def c_header(design: Any, fs: float, name: str = "phaser") -> str:
    """C99 header text with the sections (and a variable phaser's tables) and a step function.

    The cascade runs in direct form I (state: the last two inputs and outputs of each section),
    which tolerates coefficients that change every sample, as the variable phaser's do. For a
    :class:`VariableDesign`, ``NAME_coeffs(amplitude, sos)`` interpolates the table linearly
    (clamped) and ``NAME_step_at(&st, amplitude, x)`` filters one sample at that amplitude;
    estimating the amplitude is left to the controller.

    Example
    -------
    >>> from phaserkit.design import lead_phaser
    >>> text = c_header(lead_phaser(38.0, (0.01, 0.1)), 100.0, name="sma")
    >>> "sma_step" in text
    True
    """
    if not isinstance(name, str) or not name.isidentifier() or not name.isascii():
        raise ValueError(f"name: must be a C identifier, got {name!r}")
    up = name.upper()
    if isinstance(design, Phaser):
        sos = design.sos(fs)
        tables = None
    elif isinstance(design, VariableDesign):
        tables = design.sos_table(fs)
        sos = tables[0]
    else:
        raise TypeError(f"design: expected a Phaser or VariableDesign, got {type(design).__name__}")
    ns = sos.shape[0]
    out = [
        f"/* {name}: phaser sections generated by phaserkit.design (format {FORMAT_VERSION}).",
        f" * fs = {_c_num(fs)} Hz; sections b0 b1 b2 a0 a1 a2 with y = b0 x0 + b1 x1 + b2 x2 - a1 y1 - a2 y2. */",
        f"#ifndef {up}_H",
        f"#define {up}_H",
        "",
        f"#define {up}_NSEC {ns}",
        f"#define {up}_FS {_c_num(fs)}",
        "",
        f"typedef struct {{ double x1[{up}_NSEC], x2[{up}_NSEC], y1[{up}_NSEC], y2[{up}_NSEC]; }} {name}_state;",
        "",
        f"static void {name}_reset({name}_state *s)",
        "{",
        "    int i;",
        f"    for (i = 0; i < {up}_NSEC; ++i) {{ s->x1[i] = s->x2[i] = s->y1[i] = s->y2[i] = 0.0; }}",
        "}",
        "",
        "/* one sample through the cascade with the given sections (direct form I) */",
        f"static double {name}_step_with({name}_state *s, const double sos[{up}_NSEC][6], double x)",
        "{",
        "    int i;",
        f"    for (i = 0; i < {up}_NSEC; ++i) {{",
        "        const double *c = sos[i];",
        "        double y = (c[0] * x + c[1] * s->x1[i] + c[2] * s->x2[i] - c[4] * s->y1[i] - c[5] * s->y2[i]) / c[3];",
        "        s->x2[i] = s->x1[i]; s->x1[i] = x;",
        "        s->y2[i] = s->y1[i]; s->y1[i] = y;",
        "        x = y;",
        "    }",
        "    return x;",
        "}",
        "",
    ]
    if tables is None:
        out += [
            f"static const double {name}_sos[{up}_NSEC][6] = {{",
            _c_rows(sos, "    "),
            "};",
            "",
            f"static double {name}_step({name}_state *s, double x) {{ return {name}_step_with(s, {name}_sos, x); }}",
            "",
        ]
    else:
        m = tables.shape[0]
        blocks = ",\n".join("    {\n" + _c_rows(t, "        ") + "\n    }" for t in tables)
        out += [
            f"#define {up}_NAMP {m}",
            f"static const double {name}_amplitudes[{up}_NAMP] = {{{', '.join(_c_num(a) for a in design.amplitudes)}}};",
            f"static const double {name}_table[{up}_NAMP][{up}_NSEC][6] = {{",
            blocks,
            "};",
            "",
            "/* sections at an amplitude: linear interpolation between the designs, clamped */",
            f"static void {name}_coeffs(double a, double sos[{up}_NSEC][6])",
            "{",
            "    int j = 0, i, c;",
            "    double t;",
            f"    if ({up}_NAMP == 1 || a <= {name}_amplitudes[0]) {{ j = 0; t = 0.0; }}",
            f"    else if (a >= {name}_amplitudes[{up}_NAMP - 1]) {{ j = {up}_NAMP - 2; t = 1.0; }}",
            "    else {",
            f"        while (j < {up}_NAMP - 2 && a >= {name}_amplitudes[j + 1]) ++j;",
            f"        t = (a - {name}_amplitudes[j]) / ({name}_amplitudes[j + 1] - {name}_amplitudes[j]);",
            "    }",
            f"    for (i = 0; i < {up}_NSEC; ++i)",
            "        for (c = 0; c < 6; ++c)",
            f"            sos[i][c] = {up}_NAMP == 1 ? {name}_table[0][i][c]",
            f"                : (1.0 - t) * {name}_table[j][i][c] + t * {name}_table[j + 1][i][c];",
            "}",
            "",
            f"static double {name}_step_at({name}_state *s, double amplitude, double x)",
            "{",
            f"    double sos[{up}_NSEC][6];",
            f"    {name}_coeffs(amplitude, sos);",
            f"    return {name}_step_with(s, (const double (*)[6])sos, x);",
            "}",
            "",
        ]
    out += [f"#endif /* {up}_H */", ""]
    return "\n".join(out)
