"""``python -m bestview_drake.suite OUT_DIR``: regenerates the scene suite (see generate.py)."""

from bestview_drake.suite.generate import main

raise SystemExit(main())
