"""``python -m service``: the ``sigmaq`` command line (see :mod:`service.cli`)."""

import sys

from service.cli import main

sys.exit(main())
