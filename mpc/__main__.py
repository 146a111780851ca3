"""``python -m mpc``: the same command line as ``pneumatic-mpc``."""

import sys

from .cli import main

sys.exit(main())
