"""``python -m tactbench``: the same as the ``tactbench`` command."""

from tactbench.cli import main

raise SystemExit(main())
