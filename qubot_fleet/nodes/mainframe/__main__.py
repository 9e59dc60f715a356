"""`python -m qubot_fleet.nodes.mainframe`: the mainframe process (`process.py` holds its flags)."""

import sys

from qubot_fleet.nodes.mainframe.process import main

sys.exit(main())
