"""``python -m quadeso``: the command line, as the ``quadeso`` console script."""

import sys

from quadeso.cli import main

sys.exit(main())
