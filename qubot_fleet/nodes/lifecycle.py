"""Signals to a stop flag, so every node ends its loop cleanly on SIGINT or SIGTERM."""

from __future__ import annotations

import logging
import signal
import threading
from types import FrameType


class StopFlag:
    """Set by SIGINT/SIGTERM (or by `set()`); nodes poll or wait on it between ticks."""

    def __init__(self, install: bool = True) -> None:
        self._event = threading.Event()
        self.signal_name: str | None = None
        if install and threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, self._on_signal)
            signal.signal(signal.SIGTERM, self._on_signal)

    def _on_signal(self, signum: int, _frame: FrameType | None) -> None:
        self.signal_name = signal.Signals(signum).name
        self._event.set()

    def set(self) -> None:
        self._event.set()

    def is_set(self) -> bool:
        return self._event.is_set()

    def wait(self, timeout: float | None = None) -> bool:
        return self._event.wait(timeout)


def init_zenoh_logging() -> None:
    """Zenoh's own (Rust) log goes to stderr at `error` unless RUST_LOG says otherwise."""
    import zenoh

    try:
        zenoh.init_log_from_env_or("error")
    except Exception:  # already initialised in this process
        logging.getLogger(__name__).debug("zenoh logging already initialised")
