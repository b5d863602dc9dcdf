"""``python -m phaserkit.cli``: the command line (same as ``python -m phaserkit``)."""

import sys

from phaserkit.cli import main

sys.exit(main())
