"""`qubot-fleet mesh` commands: the live mesh, as `ros2 topic` shows a graph."""
