"""The one process supervisor: children under one restart policy and one stop ladder.

`launch` (through `ops.launcher.Fleet`), the benches, the experiment labs and the tests
all run their children here, so a child that dies is restarted (or not) by the same
rule and every child is stopped when the block ends, however it ends. One child is an
`ops.process.Supervised`.
"""

from __future__ import annotations

import socket
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from qubot_fleet.ops.process import Forker, Ladder, ProcessSpec, Supervised, stop_all

Restart = Literal["on-failure", "never"]


def free_port(host: str = "127.0.0.1") -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


def port_in_use(port: int, host: str = "127.0.0.1") -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError:
            return True
    return False


@dataclass(frozen=True)
class RestartPolicy:
    """Restart a child that failed (exit code not 0), with exponential backoff up to a cap,
    at most `max_restarts` times; `reset_after` seconds up earn a fresh budget."""

    mode: Restart = "never"
    max_restarts: int = 5
    backoff: float = 1.0
    backoff_cap: float = 30.0
    reset_after: float = 60.0

    def delay(self, restarts: int) -> float:
        return float(min(self.backoff * (2**restarts), self.backoff_cap))


# --- a group of children -------------------------------------------------------------------


class Supervisor:
    """Children under one restart policy and one stop ladder. Use as a context manager:
    every child is stopped when the block ends, whatever happened in it.

    With `log_dir` each child's output goes to `<log_dir>/<name>.log`; without, to a pipe.
    """

    def __init__(
        self,
        specs: Iterable[ProcessSpec] = (),
        log_dir: Path | None = None,
        policy: RestartPolicy | None = None,
        ladder: Ladder | None = None,
        forker: Forker | None = None,
    ) -> None:
        self.log_dir = log_dir
        self.forker = forker  # children whose spec says `fork` are started by it when it can
        self.policy = policy or RestartPolicy()
        self.ladder = ladder or Ladder()
        if log_dir is not None:
            log_dir.mkdir(parents=True, exist_ok=True)
        self.children: list[Supervised] = []
        for spec in specs:
            self.add(spec)

    def __enter__(self) -> Supervisor:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.stop()

    def __iter__(self) -> Iterator[Supervised]:
        return iter(self.children)

    def add(self, spec: ProcessSpec) -> Supervised:
        """Register a child (not started)."""
        log_path = self.log_dir / f"{spec.name}.log" if self.log_dir is not None else None
        child = Supervised(spec, log_path, forker=self.forker)
        self.children.append(child)
        return child

    def spawn(self, spec: ProcessSpec, ready_timeout: float | None = None) -> Supervised:
        """Register and start a child; with `ready_timeout`, wait until it is ready."""
        child = self.add(spec).start()
        if ready_timeout is not None:
            child.wait_ready(ready_timeout)
        return child

    def child(self, name: str) -> Supervised:
        """The newest child of that name."""
        for c in reversed(self.children):
            if c.name == name:
                return c
        raise KeyError(name)

    def remove(self, child: Supervised, ladder: Ladder | None = None) -> None:
        """Stop a child (by `ladder`, default the group's) and forget it."""
        child.stop(ladder or self.ladder)
        self.children.remove(child)

    def start(self, names: list[str] | None = None, ready_timeout: float = 30.0) -> None:
        """Start children in order, waiting for each one to be ready before the next."""
        for child in self.children:
            if names is None or child.name in names:
                child.start().wait_ready(ready_timeout)

    def start_all_then_wait(self, names: list[str], ready_timeout: float = 60.0) -> None:
        """Start many children at once, then wait until every one is ready."""
        started = [self.child(n).start() for n in names]
        for child in started:
            child.wait_ready(ready_timeout)

    def wait_ready(self, child: Supervised, timeout: float) -> None:
        child.wait_ready(timeout)

    def running(self) -> list[str]:
        return [c.name for c in self.children if c.alive()]

    def poll(self, now: float | None = None) -> list[str]:
        """Restart what failed (by the policy); returns a line per thing that happened."""
        now = time.monotonic() if now is None else now
        notes = []
        p = self.policy
        for child in self.children:
            if child.proc is None or child.gave_up:
                continue
            code = child.proc.poll()
            if code is None:
                if child.restarts and now - child.started_at > p.reset_after:
                    child.restarts = 0
                continue
            if child.next_start == 0.0:
                if p.mode == "never" or code == 0:
                    notes.append(f"{child.name} exited with code {code}")
                    child.gave_up = True
                elif child.restarts >= p.max_restarts:
                    notes.append(f"{child.name} exited with code {code}; {child.restarts} restarts, giving up")
                    child.gave_up = True
                else:
                    delay = p.delay(child.restarts)
                    child.next_start = now + delay
                    notes.append(f"{child.name} exited with code {code}; restarting in {delay:g} s")
            elif now >= child.next_start:
                child.restarts += 1
                child.next_start = 0.0
                child.start()
                notes.append(f"{child.name} restarted (restart {child.restarts})")
        return notes

    def supervise(
        self, should_stop: Callable[[], bool], on_note: Callable[[str], None] = print, every: float = 0.2
    ) -> None:
        """Poll until `should_stop()` or until a critical child is gone for good."""
        while not should_stop():
            for note in self.poll():
                on_note(note)
            if any(c.spec.critical and c.gave_up for c in self.children):
                on_note("a critical process is gone; stopping")
                return
            time.sleep(every)  # a polling period, not a synchronisation

    def stop(self, order: list[str] | None = None) -> dict[str, int | None]:
        """Stop children by the ladder, all together (default: all, newest first); their
        exit codes by name."""
        targets = [c for c in reversed(self.children) if order is None or c.name in order]
        stop_all(targets, self.ladder)
        return {c.name: c.returncode for c in self.children if c.proc is not None}
