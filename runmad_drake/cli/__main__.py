"""``python -m runmad_drake.cli``: the ``runmad`` command."""

import sys

from runmad_drake.cli import main

sys.exit(main())
