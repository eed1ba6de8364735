"""``python -m jturbo ...`` runs the ``jturbo`` command line (same as the installed ``jturbo`` script)."""

import sys

from jturbo.cli import main

sys.exit(main(sys.argv[1:]))
