"""The one HTML writer of the reports: a page of sections (paragraphs, tables, images), its footer."""

from __future__ import annotations

import datetime
import html
import re
import shlex
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional, Sequence, Union

import numpy as np

from .. import _atomic
from .._validate import sequence_of
from ._arguments import as_pair, as_text

__all__ = ["Section", "Cell", "command_line", "write_html"]


@dataclass(frozen=True)
class Section:
    """One part of an HTML report: a heading, paragraphs, tables and images (file names).

    Table cells are numbers (shown to 4 significant digits), strings (long file paths shortened,
    the whole path in the cell's tooltip) or :class:`Cell`.
    """

    title: str
    paragraphs: Sequence[str] = ()
    tables: Sequence[tuple[Sequence[str], Sequence[Sequence[Any]]]] = ()
    images: Sequence[str] = ()
    pre: Sequence[str] = field(default=())


@dataclass(frozen=True)
class Cell:
    """A table cell with a tooltip (`title`) and a style: ``kind="bad"`` marks it (red, bold)."""

    text: str
    title: Optional[str] = None
    kind: Optional[str] = None


_PATH_CELL = 40  # strings with a path longer than this show the file name only


def _short(text: str) -> str:
    """A long ``path [columns]`` string shortened to ``.../name [columns]``."""
    if len(text) <= _PATH_CELL or ("/" not in text and "\\" not in text):
        return text
    m = re.match(r"(\S*[/\\])([^/\\\s]+)(.*)", text)
    return f"\u2026/{m.group(2)}{m.group(3)}" if m else text


def _num(v: float) -> str:
    if np.isnan(v):
        return "\u2014"
    if np.isinf(v):
        return "\u221e" if v > 0 else "\u2212\u221e"
    return f"{v:.4g}"


def _cell(v: Any) -> str:
    if isinstance(v, Cell):
        attrs = "" if v.title is None else f" title='{html.escape(v.title)}'"
        if v.kind is not None:
            attrs += f" class='{html.escape(v.kind)}'"
        return f"<td{attrs}>{html.escape(v.text)}</td>"
    if isinstance(v, (bool, np.bool_)):
        return f"<td class='t'>{'yes' if v else 'no'}</td>"
    if isinstance(v, (float, np.floating)):
        return f"<td>{_num(float(v))}</td>"
    if isinstance(v, (int, np.integer)):
        return f"<td>{int(v)}</td>"
    text = str(v)
    short = _short(text)
    attrs = "" if short == text else f" title='{html.escape(text)}'"
    return f"<td class='t'{attrs}>{html.escape(short)}</td>"


def command_line(argv: Optional[Sequence[str]] = None) -> str:
    """The command as run, for a report's footer: ``shlex.join(["phaserkit", *argv])``
    (`argv` without the program name; ``sys.argv[1:]`` by default)."""
    args = list(sys.argv[1:] if argv is None else argv)
    return shlex.join(["phaserkit", *(str(a) for a in args)])


_CSS = (
    "body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;line-height:1.4}"
    ".tbl{max-width:100%;overflow-x:auto}"
    "table{border-collapse:collapse;margin:1em 0;font-size:0.85em;max-width:100%}"
    "td,th{border:1px solid #bbb;padding:2px 6px;text-align:right;overflow-wrap:anywhere}"
    "td.t{text-align:left}th{background:#eee}tr:nth-child(even) td{background:#f7f7f7}"
    "td.bad{color:#b00;font-weight:bold;background:#fdd}"
    "img{max-width:100%;margin:0.5em 0}"
    "pre{background:#f6f6f6;padding:0.6em;white-space:pre-wrap;overflow-wrap:anywhere;font-size:0.85em}"
    "footer{margin-top:2em;border-top:1px solid #bbb;padding-top:0.5em;font-size:0.85em;color:#444}"
    "footer code{white-space:pre-wrap;overflow-wrap:anywhere}"
)


def write_html(path: Union[str, Path], title: str, sections: Sequence[Section], *,
               command: Union[None, str, Sequence[str]] = None) -> Path:
    """Write a plain HTML page of `sections` (images are linked by relative file name).

    The footer gives the command as run (`command`: a string, or the arguments after the
    program name; :func:`command_line` of ``sys.argv`` by default), the phaserkit version and
    the date.

    Examples
    --------
    >>> write_html("/tmp/r.html", "demo", [Section("s", ["text"])])   # doctest: +SKIP
    """
    as_text(title, "title")
    sections = sequence_of(sections, Section, "sections", "report.Section")
    for k, sec in enumerate(sections):
        as_text(sec.title, f"sections[{k}].title")
        for field_name in ("paragraphs", "pre", "images"):
            items = getattr(sec, field_name)
            if isinstance(items, (str, bytes)) or not hasattr(items, "__iter__"):
                raise TypeError(f"sections[{k}].{field_name}: expected a sequence of str, got {type(items).__name__}")
            for m, item in enumerate(items if hasattr(items, "__len__") else ()):  # never consume an iterator
                as_text(item, f"sections[{k}].{field_name}[{m}]")
        if isinstance(sec.tables, (str, bytes)) or not hasattr(sec.tables, "__iter__"):
            raise TypeError(f"sections[{k}].tables: expected a sequence of (header, rows), got {type(sec.tables).__name__}")
        for m, table in enumerate(sec.tables if hasattr(sec.tables, "__len__") else ()):
            header, rows = as_pair(table, f"sections[{k}].tables[{m}]", finite=False)
            for what, v in (("header", header), ("rows", rows)):
                if isinstance(v, (str, bytes)) or not hasattr(v, "__iter__"):
                    raise TypeError(f"sections[{k}].tables[{m}] {what}: expected a sequence, got {type(v).__name__}")
            for q, row in enumerate(rows if hasattr(rows, "__len__") else ()):
                if isinstance(row, (str, bytes)) or not hasattr(row, "__iter__"):
                    raise TypeError(f"sections[{k}].tables[{m}] rows[{q}]: expected a sequence of cells, got {type(row).__name__}")
    out = [
        "<!DOCTYPE html>",
        "<html><head><meta charset='utf-8'>",
        f"<title>{html.escape(title)}</title>",
        f"<style>{_CSS}</style>",
        "</head><body>",
        f"<h1>{html.escape(title)}</h1>",
    ]
    for s in sections:
        out.append(f"<h2>{html.escape(s.title)}</h2>")
        for para in s.paragraphs:
            out.append(f"<p>{html.escape(para)}</p>")
        for block in s.pre:
            out.append(f"<pre>{html.escape(block)}</pre>")
        for header, rows in s.tables:
            out.append("<div class='tbl'><table><tr>" + "".join(f"<th>{html.escape(str(h))}</th>" for h in header)
                       + "</tr>")
            for row in rows:
                out.append("<tr>" + "".join(_cell(v) for v in row) + "</tr>")
            out.append("</table></div>")
        for img in s.images:
            out.append(f"<img src='{html.escape(img)}' alt='{html.escape(img)}'>")
    if command is None:
        cmd = command_line()
    elif isinstance(command, str):
        cmd = command
    else:
        cmd = command_line(command)
    from .. import __version__

    when = datetime.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z")
    out.append(f"<footer>phaserkit {html.escape(__version__)} &middot; {html.escape(when)} &middot; "
               f"command: <code>{html.escape(cmd)}</code></footer>")
    out.append("</body></html>")
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    _atomic.write_text(p, "\n".join(out))  # whole or not at all (an interrupt leaves the earlier page)
    return p
