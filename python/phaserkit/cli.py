"""Command line interface: ``phaserkit demo`` and the subcommands on user data.

Each subcommand lives in its own private module ``phaserkit._cli_<name>`` exposing
``add_parser(subparsers)`` and ``run(args) -> int``; this module only dispatches. Subcommands call
the library and nothing else.

Exit codes: 0 on success, 2 on bad usage or bad data (one line on stderr, never a traceback),
1 on an unexpected internal error.
"""

from __future__ import annotations

import argparse
import importlib
import os
import re
import sys
import warnings
from typing import NoReturn, Optional, Sequence

_SUBCOMMANDS = ("demo", "identify", "design", "evaluate", "fit")


class UserError(Exception):
    """A mistake of the caller (bad file, bad option value): reported in one line, exit 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # argparse's own usage errors: one line, exit 2
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="phaserkit",
        description="Hysteresis reduction by phase control: identify, design, compensate, prove.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in _SUBCOMMANDS:
        try:
            mod = importlib.import_module(f"phaserkit._cli_{name}")
        except ModuleNotFoundError as exc:  # a subcommand not built yet
            if exc.name != f"phaserkit._cli_{name}":
                raise
            continue
        p = mod.add_parser(sub)
        p.set_defaults(_run=mod.run)
    return parser


# library argument names whose command-line option is spelled differently
_OPTION_OF = {"band_hz": "band", "phi_deg": "phi_deg"}


def _option_names(msg: str, args: argparse.Namespace) -> str:
    """'band_hz: ...' -> '--band: ...' when the message names an option the user gave."""
    m = re.match(r"([A-Za-z_][A-Za-z0-9_]*)(?=[:\[ ])", msg)
    if m is None:
        return msg
    dest = _OPTION_OF.get(m.group(1), m.group(1))
    if dest.startswith("_") or getattr(args, dest, None) is None or dest == "command":
        return msg
    return "--" + dest.replace("_", "-") + msg[m.end():]


def _check_outputs(args: argparse.Namespace) -> None:
    """Output paths are checked before any work, so that a long run does not end in a path
    error: a file's folder must exist and be writable, a report folder must be a folder (or be
    creatable in a writable one)."""
    from pathlib import Path

    for opt in ("json", "predictions"):
        f = getattr(args, opt, None)
        if not f:
            continue
        p = Path(f)
        if p.is_dir():
            raise UserError(f"--{opt}: {f!r} is a folder; give a file name")
        parent = p.parent if str(p.parent) else Path(".")
        if not parent.is_dir():
            raise UserError(f"--{opt}: the folder {str(parent)!r} does not exist")
        if not os.access(parent, os.W_OK) or (p.exists() and not os.access(p, os.W_OK)):
            raise UserError(f"--{opt}: cannot write {f!r} (permission denied)")
    d = getattr(args, "out", None)
    if d:
        p = Path(d)
        if p.exists() and not p.is_dir():
            raise UserError(f"--out: {d!r} exists and is not a folder")
        base = p if p.exists() else next((q for q in p.parents if q.exists()), Path("."))
        if not os.access(base, os.W_OK):
            raise UserError(f"--out: cannot write into {str(base)!r} (permission denied)")


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    args._argv = list(sys.argv[1:] if argv is None else argv)  # the command as run, for report footers
    if getattr(args, "_run", None) is None:
        parser.print_help(sys.stderr)
        return 2
    try:
        # numpy's RuntimeWarnings on bad data would print before the one-line error: hold them,
        # and show them only when the command succeeds
        _check_outputs(args)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", RuntimeWarning)
            rc = int(args._run(args) or 0)
        for w in caught:
            warnings.showwarning(w.message, w.category, w.filename, w.lineno)
        return rc
    except (UserError, ValueError, TypeError, OSError, KeyError, MemoryError) as exc:
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        print(f"phaserkit {args.command}: error: {_option_names(msg, args)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"phaserkit {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        # Not a mistake the checks above know: still one line (exit 1, an internal error); the
        # traceback on request.
        if os.environ.get("PHASERKIT_TRACEBACK"):
            raise
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        print(
            f"phaserkit {args.command}: internal error: {type(exc).__name__}: {msg} "
            "(set PHASERKIT_TRACEBACK=1 for the traceback)",
            file=sys.stderr,
        )
        return 1


if __name__ == "__main__":
    # Run through the package module so that subcommands and this dispatcher share one UserError
    # class (as __main__, this file's classes would be distinct objects).
    from phaserkit.cli import main as _main

    sys.exit(_main())
