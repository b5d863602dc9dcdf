"""Command line: ``phaserkit demo`` and the subcommands on user data (filled in by later issues)."""

from __future__ import annotations

import argparse
import sys
from typing import Optional, Sequence


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(prog="phaserkit", description="Hysteresis reduction by phase control.")
    sub = parser.add_subparsers(dest="command")
    sub.add_parser("demo", help="simulate the preset plants")
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    print("phaserkit demo: not yet built")
    return 0


if __name__ == "__main__":
    sys.exit(main())
