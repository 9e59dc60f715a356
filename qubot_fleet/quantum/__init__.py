"""Simulated quantum hardware every QCU runs on (numpy only; never zenoh, robots or CLI)."""
