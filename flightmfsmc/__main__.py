"""``python -m flightmfsmc``: the command line."""
import sys

from .cli import main

__all__ = []      # a script: it exports nothing

sys.exit(main())
