"""The paper's distant mainframe: dispatcher (pure), ledger (SQLite), node (zenoh)."""
