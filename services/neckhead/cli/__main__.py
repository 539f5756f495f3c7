"""`python -m neckhead.cli`: the same as the `neckhead` console script."""

import sys

from neckhead.cli import main

sys.exit(main())
