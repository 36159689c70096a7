"""``python -m jaxquad.cli``: the command line, as the ``jaxquad`` program."""

import sys

from jaxquad.cli import main

sys.exit(main())
