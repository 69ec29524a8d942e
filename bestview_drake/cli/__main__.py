"""`python -m bestview_drake.cli`: the `bestview` command."""

import sys

from bestview_drake.cli import main

sys.exit(main())
