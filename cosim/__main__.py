"""``python -m cosim SCENARIO.json``: the same as ``python -m cosim.master``."""

import sys

from .simulation.master import main

sys.exit(main())
