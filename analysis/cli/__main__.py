"""``python -m simcars.analysis.cli``: the ``simcars`` command."""

import sys

from . import main

sys.exit(main())
