"""Ctrl-C on the command line: one line on stderr and exit code 130, whenever it comes.

:func:`phaserkit.cli.main` opens a :class:`Run` before anything else, before the subcommands and
numpy are imported. The run's SIGINT handler raises KeyboardInterrupt at the first Ctrl-C and
ignores the later ones, so the interrupt ends in :meth:`Run.stop` whatever the command was doing:
it removes the temporaries of outputs not yet in place (:func:`phaserkit._atomic.discard_pending`)
and prints ``phaserkit <command>: interrupted``, once. A command that ends (done, or failed with
its one-line error) calls :meth:`Run.finishing` before it reports, so that a Ctrl-C then adds
nothing.

Importing this module (or phaserkit) installs nothing: the handler is set when a run starts and
put back when it ends -- except for the program itself (``phaserkit ...``, ``python -m phaserkit``:
``main()`` without arguments), which is about to exit and keeps ignoring Ctrl-C from then on, so
that a late one cannot print a traceback on the way out. A run started with Ctrl-C ignored (a
background job) keeps it ignored.

What no Python code can cover: a Ctrl-C while the interpreter itself starts, before
``phaserkit.cli`` is imported (the default action then ends the process with no output, or Python
prints its own traceback from its start-up modules). ``import phaserkit.cli`` imports only this
module and the C part of the standard library's ``signal`` to keep that window small.

Standard library only.
"""

from __future__ import annotations

import sys

try:
    # the C module under `signal`: the same functions without importing enum (some 10 ms of
    # start-up during which a Ctrl-C could not be handled)
    import _signal as signal  # type: ignore[import-not-found]
except ImportError:  # an interpreter without it
    import signal  # type: ignore[no-redef]

TYPE_CHECKING = False  # typing is not imported for real: this module is loaded before anything heavy
if TYPE_CHECKING:
    from typing import Any, Optional

__all__ = ["EXIT_INTERRUPTED", "Run", "begin", "current"]

#: The exit code of an interrupted command (128 + SIGINT, as a shell reports it).
EXIT_INTERRUPTED = 130

_UNSET = object()


class Run:
    """One run of the command line (see the module's text)."""

    def __init__(self, program: bool = False) -> None:
        self.program = program
        self.quiet = False  # Ctrl-C now does nothing: interrupted already, or finishing
        self.interrupted = False  # the run's handler raised KeyboardInterrupt
        self.reported = False
        self._previous: Any = _UNSET
        self._unraisable: Any = sys.unraisablehook

    def _on_sigint(self, signum: int, frame: Any) -> None:
        if not self.quiet:
            self.quiet = self.interrupted = True
            raise KeyboardInterrupt

    def _on_unraisable(self, unraisable: Any) -> None:
        # The KeyboardInterrupt of the run's Ctrl-C raised where Python cannot propagate it (a
        # finalizer, a weakref callback): not a traceback-like report, the run ends as interrupted
        # all the same (dispatch checks `interrupted` when the command returns).
        if not (self.interrupted and unraisable.exc_type is KeyboardInterrupt):
            self._unraisable(unraisable)

    def start(self) -> None:
        """Take over SIGINT for the run (a Ctrl-C already ignored stays so)."""
        self._unraisable = sys.unraisablehook
        sys.unraisablehook = self._on_unraisable
        previous = signal.getsignal(signal.SIGINT)
        if previous != signal.SIG_IGN:
            try:
                self._previous = signal.signal(signal.SIGINT, self._on_sigint)
            except ValueError:  # not the main thread: Ctrl-C is the main thread's business
                pass

    def finishing(self) -> None:
        """The command is over (done or failed): further Ctrl-C are ignored while it reports, and
        the temporaries of outputs not put in place are removed."""
        self.quiet = True
        atomic = sys.modules.get("phaserkit._atomic")
        if atomic is not None:  # not imported: nothing was written
            atomic.discard_pending()

    def stop(self, command: Optional[str]) -> int:
        """The command was interrupted: clean up, say so in one line (once), return 130."""
        self.finishing()
        # CPython (3.11) marks an interrupt as unhandled when it passed through an exec() of
        # source text (the dataclasses and named tuples defined while modules are imported) and,
        # at exit, ends the process with SIGINT instead of its exit code, however the interrupt
        # was handled; running source text again clears that mark.
        exec("")
        if not self.reported:
            self.reported = True
            print(f"phaserkit{' ' + command if command else ''}: interrupted", file=sys.stderr, flush=True)
        return EXIT_INTERRUPTED

    def end(self) -> None:
        """The run is over: SIGINT's handler as it was (the program's keeps ignoring Ctrl-C)."""
        global _current
        if _current is self:
            _current = None
        if sys.unraisablehook == self._on_unraisable:
            sys.unraisablehook = self._unraisable
        if self.program:
            # SIG_IGN, not the quiet handler: Python puts a handler written in Python back to the
            # default (ending the process) while it shuts down, and leaves an ignored signal alone
            self.quiet = True
            try:
                signal.signal(signal.SIGINT, signal.SIG_IGN)
            except ValueError:
                pass
            return
        previous, self._previous = self._previous, _UNSET
        if previous is not _UNSET and previous is not None:  # None: set outside Python, not restorable
            signal.signal(signal.SIGINT, previous)  # the thread that started the run


_current: Optional[Run] = None


def begin(program: bool) -> Run:
    """Open and start the run of :func:`phaserkit.cli.main` (the one :func:`current` returns)."""
    global _current
    _current = Run(program)
    _current.start()
    return _current


def current() -> Optional[Run]:
    """The open run, if any."""
    return _current
