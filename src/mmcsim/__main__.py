"""Allow ``python -m mmcsim``."""

from mmcsim.cli import main

raise SystemExit(main())
