"""The asking side of a zygote (`ops.zygote`): start it, ask it for a child, hold that child.

Why a handle of its own: a forked child is the asker's by re-parenting (the asker is a
subreaper), not by `subprocess`, so `ForkedProcess` gives `Supervised` the few
`Popen` verbs it uses (`pid`, `poll`, `wait`, `send_signal`, `returncode`) over
`os.waitpid`, with the exit codes `Popen` would report (negative for a signal).
"""

from __future__ import annotations

import json
import logging
import os
import secrets
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import IO, Any

from qubot_fleet.ops.process import ProcessSpec
from qubot_fleet.ops.zygote import BLAS_ONE_THREAD, READY, ForkRequest, ZygoteError, set_subreaper

log = logging.getLogger("qubot_fleet.supervisor")

ZYGOTE_MODULE = "qubot_fleet.ops.zygote"


class ForkedProcess:
    """A child forked by a zygote and re-parented to this process: waited on like a Popen."""

    def __init__(self, pid: int) -> None:
        self.pid = pid
        self.returncode: int | None = None
        self.stdin: IO[str] | None = None  # a forked child reads /dev/null

    def poll(self) -> int | None:
        if self.returncode is None:
            try:
                pid, status = os.waitpid(self.pid, os.WNOHANG)
            except ChildProcessError:  # reaped elsewhere or never ours: gone, code unknown
                self.returncode = -int(signal.SIGKILL)
                return self.returncode
            if pid:
                self.returncode = os.waitstatus_to_exitcode(status)
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        deadline = None if timeout is None else time.monotonic() + timeout
        while (code := self.poll()) is None:
            if deadline is not None and time.monotonic() >= deadline:
                raise subprocess.TimeoutExpired([f"pid {self.pid}"], timeout or 0.0)
            time.sleep(0.01)  # no pidfd in the stdlib's waitpid: a short polling period
        return code

    def send_signal(self, sig: int) -> None:
        if self.poll() is None:
            os.kill(self.pid, sig)


class ZygoteClient:
    """Where to ask, and whether asking works; the caller must be a subreaper (`start`)."""

    def __init__(self, address: str, timeout: float = 10.0) -> None:
        self.address = address
        self.timeout = timeout
        self.fallbacks = 0  # starts that went to spawn because the zygote did not answer

    @classmethod
    def new(cls) -> ZygoteClient | None:
        """A client at a fresh address, this process made a subreaper; None where that fails."""
        if not set_subreaper():
            return None
        return cls(f"qubot-fleet-zygote-{os.getpid()}-{secrets.token_hex(4)}")

    def spec(self, preload: tuple[str, ...] = ()) -> ProcessSpec:
        """The zygote as a child of the supervisor (started, stopped and logged as any)."""
        args = ["--address", self.address, *(a for m in preload for a in ("--preload", m))]
        return ProcessSpec("zygote", args, ready=READY, module=ZYGOTE_MODULE, env=dict(BLAS_ONE_THREAD))

    def fork(self, spec: ProcessSpec, log_path: Path) -> ForkedProcess:
        """Ask for `python -m <spec.module> <spec.args>` logging to `log_path`; ZygoteError
        (one line) if the zygote refuses or cannot be reached."""
        if spec.module is None or spec.prefix or spec.stdin:
            raise ZygoteError(f"{spec.name}: only a module without prefix or stdin can be forked")
        req = ForkRequest(
            module=spec.module,
            args=list(spec.args),
            log=str(log_path.resolve()),
            env={"PYTHONUNBUFFERED": "1", **spec.env},
            cwd=str(spec.cwd) if spec.cwd else os.getcwd(),
            nice=spec.nice,
        )
        reply = self.ask(req.encode())
        if "error" in reply:
            raise ZygoteError(f"zygote refused {spec.name}: {reply['error']}")
        return ForkedProcess(int(reply["pid"]))

    def ask(self, raw: bytes) -> dict[str, Any]:
        """Send one raw request line, return the reply (ZygoteError when unreachable)."""
        try:
            with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
                s.settimeout(self.timeout)
                s.connect("\0" + self.address)
                s.sendall(raw if raw.endswith(b"\n") else raw + b"\n")
                buf = b""
                while b"\n" not in buf:
                    chunk = s.recv(65536)
                    if not chunk:
                        break
                    buf += chunk
        except OSError as exc:
            raise ZygoteError(f"zygote at {self.address!r} did not answer: {exc}") from None
        try:
            reply = json.loads(buf)
        except ValueError:
            raise ZygoteError("zygote closed the connection without a reply") from None
        if not isinstance(reply, dict):
            raise ZygoteError(f"zygote replied {reply!r}")
        return reply

    def start(self, spec: ProcessSpec, log_path: Path) -> ForkedProcess | None:
        """Fork by the zygote, or None (logged once per outage) so the caller spawns instead."""
        try:
            proc = self.fork(spec, log_path)
        except ZygoteError as exc:
            if not self.fallbacks:
                log.warning("%s; starting with spawn instead", exc)
                print(f"note: {exc}; starting with spawn instead", file=sys.stderr, flush=True)
            self.fallbacks += 1
            return None
        self.fallbacks = 0
        return proc
