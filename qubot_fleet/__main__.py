"""`python -m qubot_fleet` is the same as the `qubot-fleet` console script."""

from qubot_fleet.cli import main

raise SystemExit(main())
