"""The mesh layer: key expressions, payload codec, session config, query/reply helpers.

The only place that knows how the wire contract maps onto zenoh; robot, learning and
quantum code never import it.
"""
