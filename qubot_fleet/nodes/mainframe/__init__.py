"""The paper's distant mainframe as a process: ledger (SQLite), node (zenoh) around the pure dispatcher (`qubot_fleet.dispatch`)."""
