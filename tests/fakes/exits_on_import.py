"""A module that is a program: importing it exits (as a ``__main__`` module may)."""

import sys

sys.exit(3)
