"""Traffic: many qubots on one floor (docs/traffic.md).

The schedule (who holds which cell, who waits for whom, deadlocks), the joint-move
search a group's leader runs on its MQCU, the multi-agent path finding planners the
fleet is measured against (prioritized planning, PIBT, optimal CBS), and the conflict
checks a recording is proven with. Pure: no clock it was not handed, no network.
"""
