"""``python -m phaserkit``: the command line (same as the ``phaserkit`` script)."""

import sys

from phaserkit.cli import main

sys.exit(main())
