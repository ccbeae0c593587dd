"""``python -m sitl``: the same as ``sav-sitl``."""

from sitl.cli import main

raise SystemExit(main())
