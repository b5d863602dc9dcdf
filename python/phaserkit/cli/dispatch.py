"""The dispatcher of the command line: the parser of every subcommand, and errors as exit codes.

Each subcommand lives in its own module ``phaserkit.cli.<name>`` exposing
``add_parser(subparsers)`` and ``run(args) -> int``; this module only dispatches. Subcommands call
the library and nothing else.

Exit codes: 0 on success, 2 on bad usage or bad data (one line on stderr, never a traceback),
1 on an unexpected internal error, 130 when interrupted (:mod:`.interrupt`).
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import warnings
from typing import NoReturn, Optional, Sequence

# the subcommand modules import numpy and the standard library only at module level (the library's
# heavy modules inside their functions), so that `phaserkit --help` stays quick
from . import demo, design, evaluate, fit, identify, interrupt
from .errors import UserError
from .files import file_problem

__all__ = ["build_parser", "main", "version"]

# in the order of `phaserkit --help`
_SUBCOMMANDS = (demo, identify, design, evaluate, fit)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # argparse's own usage errors: one line, exit 2
        # 'argument --fs: invalid float value' -> '--fs: invalid float value', as our own messages
        message = re.sub(r"^argument ([^:]+): ", r"\1: ", message)
        self.exit(2, f"{self.prog}: error: {message}\n")


def version() -> str:
    """The installed distribution's version; the package's own when not installed (a source tree)."""
    from .. import __version__

    try:
        from importlib.metadata import PackageNotFoundError
        from importlib.metadata import version as _dist_version
    except ImportError:
        return __version__
    # (imported before the try that names them: an interrupt during the import must not leave
    # the except clause naming an unbound exception class)
    try:
        return _dist_version("phaserkit")
    except PackageNotFoundError:
        return __version__


def build_parser() -> argparse.ArgumentParser:
    """The ``phaserkit`` parser with every subcommand's (each sets ``_run``, its ``run``)."""
    parser = _Parser(
        prog="phaserkit",
        description="Hysteresis reduction by phase control: identify, design, compensate, prove.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"phaserkit {version()}",
                        help="print the version and exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for mod in _SUBCOMMANDS:
        p = mod.add_parser(sub)
        p.set_defaults(_run=mod.run)
    return parser


# The library argument names that messages start with ('fs: ...', 'band_hz[0]: ...'), and the
# option of each subcommand that feeds them; "" drops the name (a path: the message names the file
# next). A message starting with a name not listed here is left as it is.
_DATA = {"path": "", "fs": "--fs", "columns": "--columns", "key": "--key", "min_excursion": "--min-excursion"}
_OPTION_OF: dict[str, dict[str, str]] = {
    "demo": {"workers": "--workers", "plant": "--plant"},
    "identify": dict(_DATA),
    "design": {"phi_deg": "--phi-deg", "phi": "--phi-deg", "band_hz": "--band", "band": "--band",
               "order": "--order", "numtaps": "--order", "method": "--method", "amplitude": "--amplitude"},
    "evaluate": {**_DATA, "n": "--n", "lowpass_hz": "--lowpass-hz", "freq_hz": "--freq", "freqs_hz": "--freq",
                 "amplitude": "--amplitude", "amplitudes": "--amplitude", "gain": "--gain",
                 "integral_hz": "--integral-hz", "rolloff_hz": "--rolloff-hz", "periods": "--periods",
                 "placement": "--placement"},
    "fit": {**_DATA, "holdout": "--holdout", "effects": "--effects", "n_grid": "--n-grid"},
}

# Library wording inside a message, for the command line: (pattern, replacement); applied after
# the leading name is translated.
_PHRASES = (
    (re.compile(r"\bpass key=<row index>"), "choose one with --key ROW"),
    (re.compile(r", read with its name as key\b"), ", read with --key NAME"),
    (re.compile(r"^column ('[^']*') not found in"), r"--columns: column \1 not found in"),
    (re.compile(r"\bat least min_samples=(\d+) needed"), r"at least \1 needed"),
    (re.compile(r"\b(larger than|see) min_excursion\)"), r"\1 --min-excursion)"),
    (re.compile(r"\) for lowpass_hz$"), ") for --lowpass-hz"),
    (re.compile(r"\bby more than jitter=([^ ]+) of it"), r"by more than \1 of it"),
    (re.compile(r"\bcolumns \(([^)]*)\) name no"), lambda m: "--columns " + repr(",".join(
        c.strip().strip("'\"") for c in m.group(1).split(",") if c.strip())) + " names no"),
)

def _nth(k: int) -> str:
    return ("1st", "2nd", "3rd")[k] if k < 3 else f"{k + 1}th"


def _option_names(msg: str, args: argparse.Namespace) -> str:
    """A library message for the command line: 'band_hz[0]: ...' -> '--band (1st value): ...',
    'fs: ...' -> '--fs: ...', 'path: x.csv ...' -> 'x.csv ...' (see _OPTION_OF, _PHRASES)."""
    table = _OPTION_OF.get(getattr(args, "command", None) or "", {})
    m = re.match(r"([A-Za-z_][A-Za-z0-9_]*)(?:\[(\d+)\])?(?=[:\[ ])", msg)
    if m is not None and (m.group(1) in table or m.group(1) == "path"):
        opt = table.get(m.group(1), "")
        if not opt:
            msg = msg[m.end():].lstrip(": ")
        else:
            msg = opt + (f" ({_nth(int(m.group(2)))} value)" if m.group(2) is not None else "") + msg[m.end():]
    # an option followed by an index, as a subcommand's own check may write it ('--band[0]: ...')
    msg = re.sub(r"^(--[a-z][a-z-]*)\[(\d+)\]", lambda q: f"{q.group(1)} ({_nth(int(q.group(2)))} value)", msg)
    for pat, rep in _PHRASES:
        msg = pat.sub(rep, msg)
    return msg


def _os_message(exc: OSError) -> str:
    """An OSError in the one wording of file problems (no '[Errno 21]')."""
    if exc.filename is not None:
        return file_problem(exc.filename, exc)
    return (exc.strerror or str(exc) or "input/output error").strip()


# A message is cut to this many characters: a file's content echoed in it (a header of 200 MB, a
# listing of thousands of names) would otherwise fill the terminal.
MAX_MESSAGE = 200

# A number of 21 digits or more before or after the point: the full decimal expansion the native
# extension prints (1e300 as 301 digits). Python's repr never writes one (it switches to an
# exponent first), so the messages of the Python layer are left as they are.
_LONG_NUMBER = re.compile(r"(?<![\w.])-?(?:\d{21,}(?:\.\d*)?|\d*\.\d{21,})(?:[eE][-+]?\d+)?(?![\w.])")


def _readable(msg: str) -> str:
    """`msg` with long numbers in %g and cut to MAX_MESSAGE characters (ending in '...')."""
    msg = _LONG_NUMBER.sub(lambda m: f"{float(m.group()):g}", msg)
    if len(msg) > MAX_MESSAGE:
        msg = msg[: MAX_MESSAGE - 3].rstrip() + "..."
    return msg


def _message(exc: BaseException) -> str:
    """The first line of an exception's message, never its class name."""
    if isinstance(exc, OSError) and not isinstance(exc, UserError):
        return _os_message(exc)
    if isinstance(exc, MemoryError):
        return "not enough memory for this data (" + (str(exc).strip().splitlines() or ["try a shorter record"])[0] + ")"
    if isinstance(exc, KeyError) and len(exc.args) == 1:
        return f"{exc.args[0]!r} not found"
    text = str(exc).strip()
    return text.splitlines()[0] if text else "invalid input"


def _need_matplotlib() -> None:
    """--out draws figures: without matplotlib (the plain wheel) say so before any work and before
    any folder is made, rather than fail at the end of the job."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise UserError("--out: the HTML report needs matplotlib; install it with "
                        "pip install 'phaserkit[plot]' (or run without --out)") from None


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
            raise UserError(f"--{opt}: {f}: is a folder, not a file (give a file name)")
        parent = p.parent if str(p.parent) else Path(".")
        if not parent.is_dir():
            raise UserError(f"--{opt}: {parent}: no such folder (the file's folder must exist)")
        if not os.access(parent, os.W_OK) or (p.exists() and not os.access(p, os.W_OK)):
            raise UserError(f"--{opt}: cannot write {f!r} (permission denied)")
    d = getattr(args, "out", None)
    if d:
        _need_matplotlib()
        p = Path(d)
        if p.exists() and not p.is_dir():
            raise UserError(f"--out: {d}: is a file, not a folder")
        base = p if p.exists() else next((q for q in p.parents if q.exists()), Path("."))
        if not os.access(base, os.W_OK):
            raise UserError(f"--out: cannot write into {str(base)!r} (permission denied)")


def _subparser(parser: argparse.ArgumentParser, name: Optional[str]) -> Optional[argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction) and name in action.choices:
            return action.choices[name]
    return None


def _show_once(caught: list) -> None:
    """The warnings a successful command held back, each once with its count: a diverging
    simulation warns at every sample, and thousands of identical lines would bury the result."""
    counts: dict = {}
    for w in caught:
        key = (w.category, str(w.message), w.filename, w.lineno)
        counts[key] = counts.get(key, 0) + 1
    for (category, message, filename, lineno), n in counts.items():
        text = message if n == 1 else f"{message} ({n} times)"
        warnings.showwarning(category(text), category, filename, lineno)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the command line on `argv` (default ``sys.argv[1:]``); returns the exit code.

    0 on success, 2 on a mistake of the caller (one line on stderr), 1 on an internal error,
    130 when interrupted. The same as :func:`phaserkit.cli.main`, which opens the run that turns
    Ctrl-C into one line (:mod:`.interrupt`); called directly, this goes through it.
    """
    run = interrupt.current()
    if run is None:
        from . import main as guarded

        return guarded(argv)
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if extra:
        # reported by the subcommand's parser, so that the message names it ('phaserkit design: ...')
        sub = _subparser(parser, getattr(args, "command", None))
        (sub or parser).error(f"unrecognized arguments: {' '.join(extra)}")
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
        if run.interrupted:  # a Ctrl-C whose KeyboardInterrupt was swallowed on the way (see .interrupt)
            return run.stop(args.command)
        _show_once(caught)
        return rc
    except (UserError, ValueError, TypeError, OSError, KeyError, MemoryError) as exc:
        if run.interrupted:  # a Ctrl-C that came back as another exception (see phaserkit.cli.main)
            return run.stop(args.command)
        run.finishing()  # the outputs' temporaries are removed; a Ctrl-C now adds no second line
        print(f"phaserkit {args.command}: error: {_readable(_option_names(_message(exc), args))}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return run.stop(args.command)
    except BaseException as exc:
        # Not a mistake the checks above know: still one line (exit 1, an internal error); the
        # traceback on request. The native extension's panics derive from BaseException (pyo3's
        # PanicException); rust-numpy raises one when a Ctrl-C interrupts its first look-up of
        # numpy's API, which is an interrupt like any other.
        if isinstance(exc, (SystemExit, GeneratorExit)):
            raise
        if run.interrupted or (not isinstance(exc, Exception) and "KeyboardInterrupt" in str(exc)):
            return run.stop(args.command)
        run.finishing()
        if os.environ.get("PHASERKIT_TRACEBACK"):
            raise
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        print(
            f"phaserkit {args.command}: internal error: {type(exc).__name__}: {_readable(msg)} "
            "(set PHASERKIT_TRACEBACK=1 for the traceback)",
            file=sys.stderr,
        )
        return 1

