"""Command line interface: ``phaserkit demo`` and the subcommands on user data.

One module per subcommand (:mod:`.demo`, :mod:`.identify`, :mod:`.design`, :mod:`.evaluate`,
:mod:`.fit`), each exposing ``add_parser(subparsers)`` and ``run(args) -> int``: it parses, calls
the library, prints. :mod:`.dispatch` builds the parser and turns errors into exit codes;
:mod:`.errors` holds :class:`UserError`; :mod:`.files` reads and checks the users' files.

Exit codes: 0 on success, 2 on bad usage or bad data (one line on stderr, never a traceback),
1 on an unexpected internal error.
"""

from __future__ import annotations

from .dispatch import build_parser, main, version
from .errors import UserError

__all__ = ["UserError", "build_parser", "main", "version"]
