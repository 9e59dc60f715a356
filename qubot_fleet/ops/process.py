"""One supervised child process: what to run, what says it is ready, how it is stopped.

Why here, once: every child the project starts (a fleet's nodes, a bench's load
generators, a lab's router, a test's processes) is waited on and stopped the same way:
a readiness error names what was awaited and shows the child's last lines; the stop
ladder is SIGINT (a node finishes its recording), SIGTERM after a grace period, then
SIGKILL; each signal goes to the child's process group.

A child is started with subprocess in its own session (a process holding a zenoh
session must never fork, and Ctrl-C in a terminal must reach the supervisor only), or,
when its spec says `fork` and the supervisor has a zygote (`ops.zygote`), forked by
that zygote into a session of its own and waited on the same way. Its output goes
either to a log file (appended: a fleet's logs outlive the launcher) or to pipes
(stdout and stderr apart, so one stream never cuts the other's line) read line by line
on threads (a pipe never fills), for callers that parse what it prints. What says a
child is ready is `ops.readiness`; the group that restarts children is `ops.supervisor`.
"""

from __future__ import annotations

import json
import logging
import os
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, Protocol, TypeVar

from qubot_fleet.ops.readiness import Line, Ready

log = logging.getLogger("qubot_fleet.supervisor")

T = TypeVar("T")


class ProcessError(RuntimeError):
    """A child did not get ready (or did not print what was awaited) in time, or exited first."""


# --- what to run, and how to stop it ------------------------------------------------------


@dataclass
class ProcessSpec:
    """One child: what to run and what says it is ready.

    `args` go to `python -m <module>` (the CLI by default); with `module=None` they are the
    whole command line. `prefix` runs it under another command (`ip netns exec NS`).
    A `str` as `ready` means `Line(ready)`.
    """

    name: str
    args: list[str]
    ready: str | Ready | None = None
    critical: bool = False  # supervision ends without it (the fleet's router, mainframe)
    module: str | None = "qubot_fleet"
    prefix: list[str] = field(default_factory=list)
    env: dict[str, str] = field(default_factory=dict)
    cwd: Path | None = None
    stdin: bool = False  # a pipe to write commands to (`Supervised.send`)
    nice: int = 0  # added to the supervisor's niceness: a qubot yields the CPU to the router
    fork: bool = False  # may be forked by a zygote (`ops.zygote`) when the supervisor has one

    def argv(self) -> list[str]:
        head = [sys.executable, "-m", self.module] if self.module else []
        return [*self.prefix, *head, *self.args]

    def readiness(self) -> Ready | None:
        return Line(self.ready) if isinstance(self.ready, str) else self.ready


@dataclass(frozen=True)
class Ladder:
    """How a child is stopped: each signal in turn, waiting its grace before the next."""

    steps: tuple[tuple[signal.Signals, float], ...] = (
        (signal.SIGINT, 5.0),
        (signal.SIGTERM, 5.0),
        (signal.SIGKILL, 5.0),
    )

    @classmethod
    def of(cls, grace: float) -> Ladder:
        return cls(((signal.SIGINT, grace), (signal.SIGTERM, grace), (signal.SIGKILL, 5.0)))


class Child(Protocol):
    """What supervision uses of a running child: a `subprocess.Popen`, or a zygote's
    `ops.forked.ForkedProcess`."""

    pid: int
    stdin: IO[str] | None

    def poll(self) -> int | None: ...

    def wait(self, timeout: float | None = None) -> int: ...

    def send_signal(self, sig: int) -> None: ...


class Forker(Protocol):
    """Starts a child some other way than spawn (a zygote); None: spawn it instead."""

    def start(self, spec: ProcessSpec, log_path: Path) -> Child | None: ...


class _Lines:
    """The lines a child printed (the newest `keep`), numbered from 0 over all its runs."""

    def __init__(self, keep: int) -> None:
        self._buf: deque[str] = deque(maxlen=keep)
        self.count = 0
        self.cond = threading.Condition()

    def push(self, line: str) -> None:
        with self.cond:
            self._buf.append(line)
            self.count += 1
            self.cond.notify_all()

    def since(self, after: int) -> list[str]:
        with self.cond:
            first = self.count - len(self._buf)
            return list(self._buf)[max(0, after - first) :]


class Supervised:
    """A child process, run by its spec: started, restarted, read, waited on, stopped.

    With `log_path` its output is appended to that file (and read back from it when
    asked); without, it is read from its pipes on threads.
    """

    def __init__(
        self, spec: ProcessSpec, log_path: Path | None = None, keep: int = 20000, forker: Forker | None = None
    ) -> None:
        self.spec = spec
        self.name = spec.name
        self.log_path = log_path
        self.forker = forker if spec.fork and log_path is not None else None
        self.forked = False  # whether this run came from the forker
        self.proc: Child | None = None
        self.restarts = 0
        self.next_start = 0.0
        self.started_at = 0.0
        self.gave_up = False
        self.log_offset = 0  # where this run's output starts in the (appended) log
        self.run_start = 0  # index of this run's first line
        self._lines = _Lines(keep)
        self._readers: list[threading.Thread] = []
        self._pos = 0
        self._partial = b""

    def __repr__(self) -> str:
        return f"Supervised({self.name!r}, pid={self.pid}, alive={self.alive()})"

    # running
    def start(self) -> Supervised:
        """Start a (new) run; the output of earlier runs stays readable."""
        env = {**os.environ, "PYTHONUNBUFFERED": "1", **self.spec.env}
        stdin = subprocess.PIPE if self.spec.stdin else subprocess.DEVNULL
        cwd = str(self.spec.cwd) if self.spec.cwd else None
        if self.log_path is not None:
            self._pull()
            self.log_path.parent.mkdir(parents=True, exist_ok=True)
            with open(self.log_path, "ab") as fh:  # the child keeps its own copy of the descriptor
                self.log_offset = self._pos = fh.tell()
                self._partial = b""
                self.run_start = self._lines.count
                forked = self.forker.start(self.spec, self.log_path) if self.forker is not None else None
                self.forked = forked is not None
                self.proc = forked or subprocess.Popen(
                    self.spec.argv(),
                    stdout=fh,
                    stderr=subprocess.STDOUT,
                    stdin=stdin,
                    env=env,
                    cwd=cwd,
                    text=True,
                    start_new_session=True,
                )
        else:
            for reader in self._readers:
                reader.join(timeout=2)
            self.run_start = self._lines.count
            self.forked = False
            proc = subprocess.Popen(
                self.spec.argv(),
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,  # a pipe of its own: a line is never cut by the other stream
                stdin=stdin,
                env=env,
                cwd=cwd,
                text=True,
                errors="replace",
                start_new_session=True,
            )
            self.proc = proc
            self._readers = [
                threading.Thread(target=self._read, args=(stream,), name=f"read-{self.name}", daemon=True)
                for stream in (proc.stdout, proc.stderr)
            ]
            for reader in self._readers:
                reader.start()
        self.started_at = time.monotonic()
        if self.spec.nice and not self.forked:  # a forked child sets its own before it runs
            _renice(self.proc.pid, self.spec.nice)
        log.debug("started %s pid %d%s", self.name, self.proc.pid, " (forked)" if self.forked else "")
        return self

    @property
    def pid(self) -> int | None:
        return self.proc.pid if self.proc else None

    @property
    def returncode(self) -> int | None:
        return self.proc.poll() if self.proc else None

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def signal(self, sig: int) -> None:
        """Send `sig` to the child itself (not its group), if it still runs."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(sig)

    def send(self, line: str) -> None:
        """Write one line to the child's stdin (a spec with `stdin=True`)."""
        if self.proc is None or self.proc.stdin is None:
            raise ProcessError(f"{self.name} has no stdin pipe")
        self.proc.stdin.write(line.rstrip("\n") + "\n")
        self.proc.stdin.flush()

    def stop(self, ladder: Ladder | None = None) -> int | None:
        """Stop by the ladder (default: SIGINT, SIGTERM, SIGKILL, 5 s apart); the exit code."""
        stop_all([self], ladder or Ladder())
        return self.returncode

    # output
    def _read(self, stream: IO[str] | None) -> None:
        if stream is None:
            return
        for line in stream:
            self._lines.push(line.rstrip("\n"))
        stream.close()

    def _pull(self) -> None:
        """Log mode: take the lines appended to the log since the last look."""
        if self.log_path is None:
            return
        with self._lines.cond:
            try:
                with open(self.log_path, "rb") as fh:
                    fh.seek(self._pos)
                    data = fh.read()
            except OSError:
                return
            self._pos += len(data)
            *complete, self._partial = (self._partial + data).split(b"\n")
            for raw in complete:
                self._lines.push(raw.decode("utf-8", "replace").removesuffix(chr(13)))  # a CRLF line end

    def _done(self) -> bool:
        """The process has exited and everything it printed has been read."""
        if self.proc is None or self.proc.poll() is None:
            return False
        for reader in self._readers:
            reader.join(timeout=1)
        self._pull()
        return True

    def lines(self, after: int = 0) -> list[str]:
        """What the child printed, from line number `after` on (over all its runs)."""
        self._pull()
        return self._lines.since(after)

    def output(self) -> str:
        return "\n".join(self.lines())

    def tail(self, n: int = 15) -> str:
        return "\n".join(self.lines()[-n:])

    @property
    def line_count(self) -> int:
        self._pull()
        return self._lines.count

    def find(self, text: str, after: int = 0) -> str | None:
        return next((line for line in self.lines(after) if text in line), None)

    # waiting
    def wait_until(self, pred: Callable[[], T | None], timeout: float, what: str) -> T:
        """Wait for `pred()` to return something truthy, checked whenever the child prints
        and at least every 50 ms; ProcessError naming `what` if the deadline passes or the
        child exits first."""
        deadline = time.monotonic() + timeout
        while True:
            seen = self.line_count
            got = pred()
            if got:
                return got
            if self._done():
                got = pred()
                if got:
                    return got
                raise ProcessError(
                    f"{self.name} exited with code {self.returncode} while waiting for {what}; last lines:\n{self.tail()}"
                )
            left = deadline - time.monotonic()
            if left <= 0:
                raise ProcessError(
                    f"{self.name}: still waiting for {what} after {timeout:g} s; last lines:\n{self.tail()}"
                )
            with self._lines.cond:
                if self._lines.count == seen:  # woken by a new line, or after 50 ms to re-check
                    self._lines.cond.wait(min(left, 0.05))

    def wait_for(self, text: str, timeout: float = 30.0, after: int = 0) -> str:
        """The first line (from line number `after`) containing `text`."""
        return self.wait_until(lambda: self.find(text, after), timeout, f"a line with {text!r}")

    def wait_json(self, prefix: str, timeout: float = 30.0, after: int = 0) -> dict[str, Any]:
        """The JSON after `prefix` on the first line (from `after`) that starts with it."""
        line = self.wait_until(
            lambda: next((x for x in self.lines(after) if x.startswith(prefix)), None),
            timeout,
            f"a line starting {prefix!r}",
        )
        return dict(json.loads(line[len(prefix) :]))

    def last_json(self, prefix: str) -> dict[str, Any] | None:
        """The JSON after `prefix` on the newest line that starts with it."""
        for line in reversed(self.lines()):
            if line.startswith(prefix):
                return dict(json.loads(line[len(prefix) :]))
        return None

    def wait_exit(self, timeout: float) -> int:
        """Wait for this run to end and everything it printed to be read; its exit code."""
        if self.proc is None:
            raise ProcessError(f"{self.name} was never started")
        try:
            code = self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            raise ProcessError(f"{self.name}: still running after {timeout:g} s; last lines:\n{self.tail()}") from None
        self._done()
        return code

    def wait_ready(self, timeout: float = 30.0) -> None:
        """Wait for the spec's readiness condition in this run (nothing to wait for: none)."""
        ready = self.spec.readiness()
        if ready is not None:
            self.wait_until(lambda: ready.met(self), timeout, f"it to be ready ({ready})")


def _renice(pid: int, nice: int) -> None:
    """Raise a child's niceness by `nice` over ours (lowering it needs privileges anyway)."""
    try:
        os.setpriority(os.PRIO_PROCESS, pid, min(19, os.getpriority(os.PRIO_PROCESS, 0) + nice))
    except OSError as exc:
        log.warning("could not renice %d: %s", pid, exc)


def stop_all(children: Iterable[Supervised], ladder: Ladder) -> None:
    """Stop the children together: each rung's signal to every child still alive (to its
    process group), then wait that rung's grace for all of them at once."""
    children = list(children)
    live = [(c, c.proc) for c in children if c.proc is not None]
    for i, (sig, grace) in enumerate(ladder.steps):
        live = [(c, p) for c, p in live if p.poll() is None]
        if not live:
            break
        if i:
            log.warning("%s still running; sending %s", ", ".join(c.name for c, _ in live), sig.name)
        for _, p in live:  # to the child's process group, as a terminal does: its own children too
            try:
                os.killpg(p.pid, sig)
            except (ProcessLookupError, PermissionError):
                pass
        deadline = time.monotonic() + grace
        for _, p in live:
            try:
                p.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
    for c in children:
        c._done()
        if c.proc is not None and c.proc.stdin is not None:
            try:
                c.proc.stdin.close()
            except OSError:
                pass
