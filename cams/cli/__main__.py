"""``python -m cams.cli``: the ``cams`` command."""

import sys

from cams.cli import main

sys.exit(main())
