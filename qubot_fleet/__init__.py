"""qubot-fleet: the quantum robot of Dong, Chen, Zhang and Chen (2006) as a fleet of processes.

Layers, imports pointing down only (see DESIGN.md):
quantum -> learning -> robot -> messages + mesh -> nodes -> cli.
"""

__version__ = "0.1.0"
