"""`python -m ftedge.export`: the same command as ftedge-export."""

from ftedge.export.cli import main

raise SystemExit(main())
