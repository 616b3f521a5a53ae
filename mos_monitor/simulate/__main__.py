"""``python -m mos_monitor.simulate``: the ``simulate`` command."""

import sys

from .cli import main

sys.exit(main())
