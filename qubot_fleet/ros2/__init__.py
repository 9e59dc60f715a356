"""ROS 2 views of the fleet: rmw_zenoh's graph (keys, liveliness tokens, QoS) and the
standard messages built from the contract's, serialised as CDR by `rosbags`.

Pure: nothing here opens a session or reads a clock; nodes hand in what they publish.
"""
