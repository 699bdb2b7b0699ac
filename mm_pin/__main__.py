"""``python -m mm_pin`` runs the command line."""

from .cli import main

raise SystemExit(main())
