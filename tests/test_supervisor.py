"""The one supervisor with real child processes and real signals: readiness on a line, a
port or a file (in this run only), the stop ladder rung by rung, restarts, stdin."""

from __future__ import annotations

import signal
import sys
from pathlib import Path

import pytest
from conftest import wait_until

from qubot_fleet.ops.process import Ladder, ProcessError, ProcessSpec, Supervised
from qubot_fleet.ops.readiness import FileExists, Line, PortOpen
from qubot_fleet.ops.supervisor import RestartPolicy, Supervisor, free_port

FAST = Ladder(((signal.SIGINT, 1.0), (signal.SIGTERM, 1.0), (signal.SIGKILL, 5.0)))

# Waits for a file the test creates, deletes it, says "ready" and idles: each run needs its own file.
GATED = """
import pathlib, sys, time
gate = pathlib.Path(sys.argv[1])
print("starting", flush=True)
while not gate.exists():
    time.sleep(0.01)
gate.unlink()
print("ready", flush=True)
time.sleep(120)
"""


def python(name: str, code: str, *args: str, **kw: object) -> ProcessSpec:
    return ProcessSpec(name, [sys.executable, "-c", code, *args], module=None, **kw)  # type: ignore[arg-type]


@pytest.mark.parametrize("logged", [False, True], ids=["pipe", "log"])
def test_ready_line_counts_only_in_the_current_run(tmp_path: Path, logged: bool) -> None:
    gate = tmp_path / "gate"
    with Supervisor(log_dir=tmp_path / "logs" if logged else None, ladder=FAST) as sup:
        child = sup.spawn(python("gated", GATED, str(gate), ready="ready"))
        child.wait_for("starting", timeout=20)
        assert not Line("ready").met(child)
        gate.touch()
        child.wait_ready(20)
        child.signal(signal.SIGKILL)
        assert child.proc is not None and child.proc.wait(10) == -signal.SIGKILL
        child.start()  # a second run: the first run's ready line must not count
        child.wait_for("starting", timeout=20, after=child.run_start)
        assert child.find("ready") is not None and not Line("ready").met(child)
        gate.touch()
        child.wait_ready(20)
        assert child.lines().count("ready") == 2
    if logged:
        assert (tmp_path / "logs" / "gated.log").read_text().count("ready\n") == 2


def test_ready_on_an_open_port_and_on_a_written_file(tmp_path: Path) -> None:
    port = free_port()
    listen = f"import socket, time\ns = socket.socket()\ns.bind(('127.0.0.1', {port}))\ns.listen()\ntime.sleep(120)"
    out = tmp_path / "out.txt"
    write = f"import pathlib, time\npathlib.Path({str(out)!r}).write_text('x')\ntime.sleep(120)"
    with Supervisor(ladder=FAST) as sup:
        server = sup.spawn(python("server", listen, ready=PortOpen(port)), ready_timeout=20)
        assert PortOpen(port).met(server)
        sup.spawn(python("writer", write, ready=FileExists(out, nonempty=True)), ready_timeout=20)
        assert out.read_text() == "x"
    assert not PortOpen(port).met(server)  # stopped with the block


def test_a_child_that_exits_before_it_is_ready_is_named_with_its_last_lines() -> None:
    with Supervisor(ladder=FAST) as sup:
        child = sup.add(python("early", "print('no config here'); raise SystemExit(3)", ready="ready"))
        with pytest.raises(ProcessError) as err:
            sup.start(ready_timeout=20)
    text = str(err.value)
    assert "early exited with code 3 while waiting for it to be ready (a line with 'ready')" in text
    assert "no config here" in text and child.returncode == 3


def test_a_wait_that_times_out_says_what_it_waited_for() -> None:
    with Supervisor(ladder=FAST) as sup:
        child = sup.spawn(python("quiet", "import time; print('hello', flush=True); time.sleep(120)"))
        child.wait_for("hello", timeout=20)
        with pytest.raises(ProcessError, match=r"(?s)quiet: still waiting for a line with 'never' after 0.3 s.*hello"):
            child.wait_for("never", timeout=0.3)


IGNORES = """
import signal, subprocess, sys, time
for name in sys.argv[1:]:
    signal.signal(getattr(signal, name), signal.SIG_IGN)
grandchild = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
print(f"armed {grandchild.pid}", flush=True)
time.sleep(120)
"""


def _gone(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] in ("Z", "X")
    except OSError:
        return True


@pytest.mark.parametrize(
    ("ignored", "code"),
    [((), -signal.SIGINT), (("SIGINT",), -signal.SIGTERM), (("SIGINT", "SIGTERM"), -signal.SIGKILL)],
    ids=["sigint", "sigterm", "sigkill"],
)
def test_the_stop_ladder_goes_only_as_far_as_needed(ignored: tuple[str, ...], code: int) -> None:
    sup = Supervisor(ladder=FAST)
    child = sup.spawn(python("stubborn", IGNORES, *ignored))
    grandchild = int(child.wait_for("armed", timeout=20).split()[1])
    assert sup.stop() == {"stubborn": code}
    # each rung goes to the process group (the grandchild inherited the ignores): it dies too
    wait_until(lambda: _gone(grandchild), 5, f"grandchild {grandchild} gone")


def test_restart_policy_backs_off_and_gives_up(tmp_path: Path) -> None:
    policy = RestartPolicy("on-failure", max_restarts=2, backoff=0.05, backoff_cap=0.1)
    with Supervisor([python("bad", "raise SystemExit(4)")], log_dir=tmp_path, policy=policy, ladder=FAST) as sup:
        sup.start()
        notes: list[str] = []
        wait_until(lambda: notes.extend(sup.poll()) or any("giving up" in n for n in notes), 20, "giving up")
    assert notes[0] == "bad exited with code 4; restarting in 0.05 s"
    assert [n for n in notes if "restarted" in n] == ["bad restarted (restart 1)", "bad restarted (restart 2)"]
    assert notes[-1] == "bad exited with code 4; 2 restarts, giving up"


def test_lines_to_stdin_and_json_back() -> None:
    echo = "import json, sys\nfor line in sys.stdin:\n    print('got ' + json.dumps({'n': len(line)}), flush=True)"
    with Supervisor(ladder=FAST) as sup:
        child: Supervised = sup.spawn(python("echo", echo, stdin=True))
        child.send("abc")
        assert child.wait_json("got ", timeout=20) == {"n": 4}
        child.send("abcdef")
        child.wait_for('{"n": 7}', timeout=20)
        assert child.last_json("got ") == {"n": 7}
