"""`python -m ftedge.quantize`: the same command as ftedge-quantize."""

from ftedge.quantize.cli import main

raise SystemExit(main())
