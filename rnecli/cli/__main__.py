"""``python -m rnecli.cli``: the same command line as the ``rnecli`` console script."""

import sys

from . import main

sys.exit(main())
