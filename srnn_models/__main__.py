"""``python -m srnn_models ...`` is the ``srnn`` command."""

from .cli import main

raise SystemExit(main())
