"""``python -m jturbo ...`` runs the ``jturbo`` command line (same as the installed ``jturbo`` script)."""

from jturbo.cli import console_main

console_main()
