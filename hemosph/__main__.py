"""``python -m hemosph ...``: the ``hemosph`` command line (hemosph.app.cli)."""

import sys

from hemosph.app.cli import main

sys.exit(main())
