"""A zygote: one process that has imported the qubot's stack and forks a child per request.

Why: a qubot spends seconds importing numpy, pydantic, zenoh and the project before its
first tick, and each interpreter keeps a private copy of every module it built. Forked
from a process that has done that once, a child starts at `runpy` time and shares those
pages copy-on-write with the zygote and its siblings (multiprocessing's forkserver
does the same). Each child is still a process of its own: its own MQCU, its own zenoh
session opened after the fork, its own log, its own process group.

Why it holds no thread: `fork` copies only the calling thread, so a lock another thread
held stays locked forever in the child (malloc's, the GIL's helpers, a BLAS pool's).
The zygote never opens a zenoh session (that starts Rust runtime threads), sets the BLAS
pools to one thread before numpy loads, and before every fork counts the entries of
/proc/self/task: anything but one refuses the request with a one-line error. Importing
the `zenoh` module itself starts no thread (measured: /proc/self/task holds 1 entry
after `import zenoh`, 2 after `import numpy` unless OPENBLAS_NUM_THREADS=1, 1 with it).
`gc.freeze()` before serving moves every object built so far out of the collector's
reach, so a collection in a child does not write to (and un-share) the zygote's pages.

Supervision stays exact by a double fork onto a subreaper: the process that asks (the
launcher, a bench, a test) marks itself PR_SET_CHILD_SUBREAPER; the zygote forks an
intermediate that forks the child and exits at once, so the child is re-parented to the
asker, which `waitpid`s it like its own (`ForkedProcess`, a small Popen-like handle):
exit codes, signals and the stop ladder's group signals (the child calls `setsid`) are
those of a spawned child. The alternative, the zygote reporting exit codes over its
socket, would make the zygote a second supervisor and lose every code when it dies.

The wire: a Unix socket in the abstract namespace (no file to clean up, no path-length
limit), one JSON request line and one JSON reply line per connection, peers checked to
be this user (SO_PEERCRED). A bad request gets `{"error": ...}`, is counted and logged,
and the zygote keeps serving.
"""

from __future__ import annotations

import argparse
import atexit
import gc
import importlib
import importlib.util
import json
import os
import runpy
import signal
import socket
import struct
import sys
import threading
import time
import traceback
import warnings
from dataclasses import dataclass, field
from typing import Any

BLAS_ONE_THREAD = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
# What every qubot imports anyway: loaded once here, shared by every child.
PRELOAD = (
    "numpy",
    "numpy.random",
    "pydantic",
    "pydantic.plugin._loader",
    "importlib.metadata",
    "csv",
    "zenoh",
    "qubot_fleet.cli",
    "qubot_fleet.cli.flags",
    "qubot_fleet.cli.commands.qubot",
    "qubot_fleet.nodes.qubot",
    "qubot_fleet.quantum.qiskit_backend",
    "qubot_fleet.robot.joint_search",
    "qubot_fleet.ros2.flags",
    "qubot_fleet.traffic.joint",
    "qubot_fleet.world.frontier",
)
MAX_REQUEST = 64 * 1024
READY = "zygote ready"
_PR_SET_CHILD_SUBREAPER = 36


class ZygoteError(RuntimeError):
    """The zygote refused a request, or could not be reached: one line."""


def threads() -> int:
    """Threads of this process, as the kernel counts them (Python's list misses foreign ones)."""
    return len(os.listdir("/proc/self/task"))


def set_subreaper() -> bool:
    """Make this process the reaper of its orphaned descendants (Linux prctl); False where
    that is not possible, and then the caller must not use a zygote."""
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        return bool(libc.prctl(_PR_SET_CHILD_SUBREAPER, 1, 0, 0, 0) == 0)
    except (OSError, AttributeError):
        return False


# --- the request --------------------------------------------------------------------------


@dataclass(frozen=True)
class ForkRequest:
    """`python -m <module> <args>` with these env additions, in `cwd`, output appended to `log`."""

    module: str
    args: list[str]
    log: str
    env: dict[str, str] = field(default_factory=dict)
    cwd: str | None = None
    nice: int = 0  # added to the zygote's niceness in the child

    @classmethod
    def parse(cls, raw: bytes) -> ForkRequest:
        """ValueError (one line) for anything that is not a well-formed request."""
        if len(raw) > MAX_REQUEST:
            raise ValueError(f"request of {len(raw)} bytes is over {MAX_REQUEST}")
        try:
            obj = json.loads(raw)
        except (ValueError, UnicodeDecodeError) as exc:
            raise ValueError(f"request is not JSON: {exc}") from None
        if not isinstance(obj, dict):
            raise ValueError("request is not a JSON object")
        module, args, log, env = obj.get("module"), obj.get("args", []), obj.get("log"), obj.get("env", {})
        cwd, nice = obj.get("cwd"), obj.get("nice", 0)
        if not isinstance(module, str) or not module:
            raise ValueError("request has no module")
        if not isinstance(args, list) or not all(isinstance(a, str) for a in args):
            raise ValueError("request args must be a list of strings")
        if not isinstance(log, str) or not log:
            raise ValueError("request has no log file")
        if not isinstance(env, dict) or not all(isinstance(k, str) and isinstance(v, str) for k, v in env.items()):
            raise ValueError("request env must map strings to strings")
        if cwd is not None and not isinstance(cwd, str):
            raise ValueError("request cwd must be a string")
        if not isinstance(nice, int) or not 0 <= nice <= 19:
            raise ValueError("request nice must be an integer in 0..19")
        try:
            found = importlib.util.find_spec(module)
        except (ImportError, ValueError):
            found = None
        if found is None:
            raise ValueError(f"unknown module {module!r}")
        return cls(module, list(args), log, dict(env), cwd, nice)

    def encode(self) -> bytes:
        body = {"module": self.module, "args": self.args, "log": self.log, "env": self.env, "cwd": self.cwd}
        return json.dumps({**body, "nice": self.nice}).encode() + b"\n"


# --- the zygote process ----------------------------------------------------------------------


class Zygote:
    """The serving loop: one request at a time on one thread (the only thread)."""

    def __init__(self, address: str) -> None:
        self.address = address
        self.bad = 0
        self.forked = 0
        self.listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self.listener.bind("\0" + address)
        self.listener.listen(64)

    def serve(self, stopping: list[bool]) -> None:
        while not stopping:
            try:
                conn, _ = self.listener.accept()
            except InterruptedError:
                continue
            except OSError:
                if stopping:
                    return
                raise
            with conn:
                self._answer(conn)

    def _answer(self, conn: socket.socket) -> None:
        conn.settimeout(5.0)
        try:
            reply = self._handle(conn)
        except (OSError, ValueError, ZygoteError) as exc:
            self.bad += 1
            reply = {"error": str(exc).splitlines()[0] if str(exc) else type(exc).__name__}
            print(f"zygote: refused a request ({self.bad} so far): {reply['error']}", flush=True)
        try:
            conn.sendall(json.dumps(reply).encode() + b"\n")
        except OSError:
            pass

    def _handle(self, conn: socket.socket) -> dict[str, Any]:
        creds = conn.getsockopt(socket.SOL_SOCKET, socket.SO_PEERCRED, struct.calcsize("3i"))
        _pid, uid, _gid = struct.unpack("3i", creds)
        if uid != os.getuid():
            raise ZygoteError(f"peer uid {uid} is not this user's")
        raw = _read_line(conn)
        req = ForkRequest.parse(raw)
        n = threads()
        if n != 1:
            raise ZygoteError(f"{n} threads exist in the zygote; refusing to fork (a fork copies only one)")
        pid = self._fork(req, conn)
        self.forked += 1
        return {"pid": pid}

    def _fork(self, req: ForkRequest, conn: socket.socket) -> int:
        """Double fork: the intermediate forks the child, tells its pid and exits, so the
        child is re-parented to the asker's subreaper."""
        read_end, write_end = os.pipe()
        sys.stdout.flush()
        sys.stderr.flush()
        middle = os.fork()
        if middle == 0:  # the intermediate
            os.close(read_end)
            try:
                child = os.fork()
                if child == 0:
                    os.close(write_end)
                    self.listener.close()
                    conn.close()
                    _become_child(req)  # never returns
                os.write(write_end, str(child).encode())
            finally:
                os._exit(0)
        os.close(write_end)
        with os.fdopen(read_end, "rb") as fh:
            data = fh.read()
        os.waitpid(middle, 0)
        if not data:
            raise ZygoteError("the intermediate process died before it forked the child")
        return int(data)


def _read_line(conn: socket.socket) -> bytes:
    buf = b""
    while b"\n" not in buf:
        chunk = conn.recv(65536)
        if not chunk:
            break
        buf += chunk
        if len(buf) > MAX_REQUEST:
            raise ValueError(f"request over {MAX_REQUEST} bytes")
    return buf.split(b"\n", 1)[0]


def _become_child(req: ForkRequest) -> None:
    """In the child: a session of its own, its log as stdio, its env and cwd, Python's
    default signal handlers, then the module as __main__; exits with the module's code."""
    code = 1
    interrupted = False
    try:
        os.setsid()
        fd = os.open(req.log, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
        null = os.open(os.devnull, os.O_RDONLY)
        os.dup2(null, 0)
        os.dup2(fd, 1)
        os.dup2(fd, 2)
        os.close(fd)
        os.close(null)
        for sig in (signal.SIGTERM, signal.SIGHUP, signal.SIGCHLD, signal.SIGUSR1, signal.SIGUSR2):
            signal.signal(sig, signal.SIG_DFL)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.signal(signal.SIGPIPE, signal.SIG_IGN)  # as a fresh interpreter has it
        os.environ.update(req.env)
        if req.cwd:
            os.chdir(req.cwd)
        if req.nice:
            os.nice(req.nice)
        # the zygote's objects stay frozen: a collection that walked them would write to
        # their headers and un-share their pages; the child's own objects are collected
        sys.argv = [req.module, *req.args]
        # runpy warns when the module is imported already (the zygote preloaded it): the
        # run is a fresh copy as __main__, as `python -m` makes one beside any import of it
        warnings.filterwarnings(
            "ignore", message=".*found in sys.modules after import of package", category=RuntimeWarning
        )
        try:
            runpy.run_module(req.module, run_name="__main__", alter_sys=True)
            code = 0
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
            if exc.code is not None and not isinstance(exc.code, int):
                print(exc.code, file=sys.stderr)
        except KeyboardInterrupt:  # as an interpreter does: the traceback, then death by SIGINT
            traceback.print_exc()
            interrupted = True
        except BaseException:
            traceback.print_exc()
            code = 1
        shutdown = getattr(threading, "_shutdown", None)  # join non-daemon threads, as at exit
        if shutdown is not None:
            shutdown()
        atexit._run_exitfuncs()
    finally:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
            if interrupted:
                signal.signal(signal.SIGINT, signal.SIG_DFL)
                os.kill(os.getpid(), signal.SIGINT)
        finally:
            os._exit(code)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m qubot_fleet.ops.zygote", description=__doc__.splitlines()[0])
    parser.add_argument("--address", required=True, help="abstract Unix socket name to serve on")
    parser.add_argument("--preload", action="append", default=[], metavar="MODULE", help="also import MODULE")
    args = parser.parse_args(argv)
    for key, value in BLAS_ONE_THREAD.items():  # before numpy loads: a BLAS pool is threads
        os.environ.setdefault(key, value)
    t0 = time.monotonic()
    for name in (*PRELOAD, *args.preload):
        try:
            importlib.import_module(name)
        except Exception as exc:  # a module that fails here fails in its child too, with its traceback
            print(f"zygote: could not preload {name}: {exc}", flush=True)
    _warm()
    stopping: list[bool] = []

    def stop(_sig: int, _frame: object) -> None:
        stopping.append(True)
        zygote.listener.close()

    try:
        zygote = Zygote(args.address)
    except OSError as exc:
        print(f"zygote: cannot serve on {args.address!r}: {exc}", file=sys.stderr, flush=True)
        return 1
    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    gc.collect()
    gc.freeze()
    print(f"{READY}: {len(sys.modules)} modules in {time.monotonic() - t0:.2f} s, {threads()} thread", flush=True)
    zygote.serve(stopping)
    print(f"zygote stopped: {zygote.forked} forked, {zygote.bad} refused", flush=True)
    return 0


def _warm() -> None:
    """Parse the shipped worlds once: what a qubot imports lazily on that path (package
    resources, the parser's helpers) is then loaded here, shared."""
    try:
        from pydantic.plugin._loader import get_plugins

        get_plugins()  # the entry-point scan every pydantic model's build would do first
    except ImportError:
        pass
    try:
        from qubot_fleet.world.grid import load_world, shipped_worlds

        for name in shipped_worlds():
            load_world(name)
    except (ImportError, OSError, ValueError):
        pass


if __name__ == "__main__":
    raise SystemExit(main())
