"""What says a child is ready: a line it printed, a port it opened, a file it wrote.

Why apart from `ops.process`: these are values a spec names (`ProcessSpec.ready`), each
one question a supervisor asks a running child; the child's running is elsewhere.
"""

from __future__ import annotations

import socket
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

if TYPE_CHECKING:
    from qubot_fleet.ops.process import Supervised


class Ready(Protocol):
    def met(self, child: Supervised) -> bool: ...


@dataclass(frozen=True)
class Line:
    """Ready once this run of the child printed a line containing `text`."""

    text: str

    def met(self, child: Supervised) -> bool:
        return child.find(self.text, after=child.run_start) is not None

    def __str__(self) -> str:
        return f"a line with {self.text!r}"


@dataclass(frozen=True)
class PortOpen:
    """Ready once a TCP connection to host:port is accepted."""

    port: int
    host: str = "127.0.0.1"

    def met(self, child: Supervised) -> bool:
        try:
            with socket.create_connection((self.host, self.port), timeout=0.2):
                return True
        except OSError:
            return False

    def __str__(self) -> str:
        return f"port {self.host}:{self.port} open"


@dataclass(frozen=True)
class FileExists:
    """Ready once the file exists (and, with `nonempty`, holds at least one byte)."""

    path: Path
    nonempty: bool = False

    def met(self, child: Supervised) -> bool:
        try:
            return self.path.stat().st_size > 0 or not self.nonempty
        except OSError:
            return False

    def __str__(self) -> str:
        return f"file {self.path}{' written' if self.nonempty else ''}"
