"""The mainframe's rules: the task lifecycle and the batch auction as a pure state machine
(events in with `now`, actions out), below the nodes; `dispatcher.py` is the way in."""
