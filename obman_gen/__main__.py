"""``python -m obman_gen``: the ``obman-gen`` command line."""
import sys

from obman_gen.cli import main

sys.exit(main())
