"""`qubot-fleet traffic` commands: the mainframe's traffic schedule."""
