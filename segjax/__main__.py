"""``python -m segjax``: the same as the ``segjax`` command."""

from .cli import main

raise SystemExit(main())
