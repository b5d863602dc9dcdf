"""Command line interface: ``phaserkit demo`` and the subcommands on user data.

One module per subcommand (:mod:`.demo`, :mod:`.identify`, :mod:`.design`, :mod:`.evaluate`,
:mod:`.fit`), each exposing ``add_parser(subparsers)`` and ``run(args) -> int``: it parses, calls
the library, prints. :mod:`.dispatch` builds the parser and turns errors into exit codes;
:mod:`.errors` holds :class:`UserError`; :mod:`.files` reads and checks the users' files and
writes the outputs; :mod:`.interrupt` turns Ctrl-C into one line.

Exit codes: 0 on success, 2 on bad usage or bad data (one line on stderr, never a traceback),
1 on an unexpected internal error, 130 when interrupted (Ctrl-C).

This package is light on purpose: importing it loads the standard library's ``signal`` and
``threading`` only, and :func:`main` takes over Ctrl-C before it imports the dispatcher (and with
it numpy), so that a Ctrl-C during those imports is one line and exit 130 too.
"""

from __future__ import annotations

import sys

from . import interrupt
from .errors import UserError

__all__ = ["UserError", "build_parser", "main", "version"]

TYPE_CHECKING = False  # typing is not imported for real: see the module's text
if TYPE_CHECKING:
    from typing import Any, Optional, Sequence

# the subcommands' names, to word an interrupt that comes before the parser exists
# (dispatch._SUBCOMMANDS in order; tests/cli/test_cli_interrupt.py checks they agree)
COMMANDS = ("demo", "identify", "design", "evaluate", "fit")


def _command(argv: Optional[Sequence[str]]) -> Optional[str]:
    args = list(sys.argv[1:] if argv is None else argv)
    return next((str(a) for a in args if str(a) in COMMANDS), None)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the command line on `argv` (default ``sys.argv[1:]``); returns the exit code.

    0 on success, 2 on a mistake of the caller (one line on stderr), 1 on an internal error,
    130 when interrupted (one line on stderr, at any moment of the run; see
    :mod:`phaserkit.cli.interrupt`).
    """
    run = None
    try:
        run = interrupt.begin(program=argv is None)
        from . import dispatch  # numpy and the subcommands: after Ctrl-C is taken over

        return dispatch.main(argv)
    except BaseException as exc:
        # A Ctrl-C may come back as another exception: numpy turns one during its import into an
        # ImportError. Once the run's handler has fired, whatever follows is the interrupt.
        if not isinstance(exc, KeyboardInterrupt) and not (run is not None and run.interrupted):
            raise
        run = run or interrupt.current() or interrupt.Run(program=argv is None)
        return run.stop(_command(argv))
    finally:
        if run is not None:
            run.end()


def __getattr__(name: str) -> Any:
    # the dispatcher's names, imported when asked for (importing them imports numpy)
    if name in ("build_parser", "version"):
        from . import dispatch

        return getattr(dispatch, name)
    raise AttributeError(f"module 'phaserkit.cli' has no attribute {name!r}")
