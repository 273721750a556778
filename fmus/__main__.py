"""``python -m fmus`` is ``python -m fmus.build``."""

import sys

from .build import main

sys.exit(main())
