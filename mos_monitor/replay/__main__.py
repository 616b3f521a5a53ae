"""``python -m mos_monitor.replay``: the ``replay`` command."""

import sys

from .cli import main

sys.exit(main())
