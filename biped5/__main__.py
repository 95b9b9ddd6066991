"""``python -m biped5``: the same command line as the ``biped5`` script."""

import sys

from .entry import main

sys.exit(main())
