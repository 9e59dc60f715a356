"""Shared fixtures: free loopback ports, real child processes, a real zenoh router, and
`wait_until`, the way a test waits for something to happen.

Children run under the one supervisor (`ops.supervisor`): started with subprocess (never
fork a process holding a zenoh session) and always stopped at teardown, whatever the
test did.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TypeVar

import pytest

from qubot_fleet.ops.fleet_plan import router_spec
from qubot_fleet.ops.process import Ladder, ProcessSpec, Supervised
from qubot_fleet.ops.supervisor import Supervisor, free_port

__all__ = ["ROOT", "CliRun", "Processes", "Router", "Supervised", "free_port", "run_cli", "start_router", "wait_until"]

ROOT = Path(__file__).resolve().parent.parent
T = TypeVar("T")


@pytest.hookimpl(trylast=True)
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Files marked `long` (tens of seconds each) go first, each group in the random order
    pytest-randomly gave it: xdist hands out whole files in this order, so the suite does
    not end with one worker still running a long file while the others are idle."""
    items.sort(key=lambda item: item.get_closest_marker("long") is None)


def wait_until(condition: Callable[[], T], timeout: float, what: str | Callable[[], str], every: float = 0.02) -> T:
    """Wait until `condition()` returns something truthy and return it; fail naming `what`
    (a callable is asked at that moment, so it can say what was seen instead) when
    `timeout` seconds pass first. The check every `every` seconds is a poll of the
    condition itself, not a guess at how long things take."""
    deadline = time.monotonic() + timeout
    while True:
        got = condition()
        if got:
            return got
        if time.monotonic() >= deadline:
            raise AssertionError(f"not {what() if callable(what) else what} within {timeout:g} s")
        time.sleep(every)


class Processes:
    """The test's child processes, under the one supervisor (`ops.supervisor`) with a short
    stop ladder; `close()` stops every one, whatever the test did."""

    def __init__(self) -> None:
        self.supervisor = Supervisor(ladder=Ladder.of(3.0))

    @property
    def children(self) -> list[Supervised]:
        return self.supervisor.children

    def start(
        self,
        *args: str,
        name: str | None = None,
        env: dict[str, str] | None = None,
        cwd: Path | None = None,
        prefix: list[str] | None = None,
    ) -> Supervised:
        """`python -m qubot_fleet ARGS...` (under `prefix`, e.g. `ip netns exec NS`)."""
        spec = ProcessSpec(name or args[0], list(args), env=env or {}, cwd=cwd or ROOT, prefix=prefix or [])
        return self.supervisor.spawn(spec)

    def command(self, argv: list[str], name: str, stdin: bool = False) -> Supervised:
        """Any command line (a test's own helper script, `python -c ...`)."""
        return self.supervisor.spawn(ProcessSpec(name, argv, module=None, cwd=ROOT, stdin=stdin))

    def close(self) -> None:
        self.supervisor.stop()


@pytest.fixture
def procs() -> Iterator[Processes]:
    p = Processes()
    try:
        yield p
    finally:
        p.close()


class Router:
    def __init__(self, child: Supervised, endpoint: str) -> None:
        self.child = child
        self.endpoint = endpoint

    @property
    def mesh_args(self) -> list[str]:
        return ["-e", self.endpoint]


def start_router(procs: Processes, port: int | None = None) -> Router:
    endpoint = f"tcp/127.0.0.1:{port or free_port()}"
    child = procs.supervisor.spawn(router_spec(endpoint), ready_timeout=20)
    return Router(child, endpoint)


@pytest.fixture
def router(procs: Processes) -> Router:
    return start_router(procs)


@pytest.fixture
def session(router: Router) -> Iterator[object]:
    """A zenoh session in this test process, connected to the test's router."""
    from qubot_fleet.mesh.session import MeshOptions, open_session

    with open_session(MeshOptions(mode="peer", connect=[router.endpoint])) as s:
        yield s


class CliRun:
    """What an in-process `qubot-fleet` command returned and printed."""

    def __init__(self, returncode: int, stdout: str, stderr: str) -> None:
        self.returncode, self.stdout, self.stderr = returncode, stdout, stderr


def run_cli(*args: str) -> CliRun:
    """Run a `qubot-fleet` command in this process (only for commands that open no zenoh session)."""
    import contextlib
    import io

    from qubot_fleet.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main(list(args))
        except SystemExit as exc:
            rc = int(exc.code or 0)
    return CliRun(rc, out.getvalue(), err.getvalue())
