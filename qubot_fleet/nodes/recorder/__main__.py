"""`python -m qubot_fleet.nodes.recorder`: the recorder process (`node.py` holds its flags)."""

import sys

from qubot_fleet.nodes.recorder.node import main

sys.exit(main())
