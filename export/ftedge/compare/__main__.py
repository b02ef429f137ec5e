"""`python -m ftedge.compare`: the same command as ftedge-compare."""

from ftedge.compare.cli import main

raise SystemExit(main())
