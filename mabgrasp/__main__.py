"""``python -m mabgrasp``: the ``mabgrasp`` command, without depending on PATH."""

import sys

from mabgrasp.cli.main import main

sys.exit(main())
