"""Chaos: a fleet runs tasks for M minutes while it is attacked on a seeded schedule.

The fleet is what `launch` starts (router, mainframe with ledger and rolled recordings,
N qubots as clients), supervised with restart on failure. Attacks (`schedule`, a pure
function of the seed): qubots SIGKILLed (one holding a task when there is one), router
blips (SIGKILL; the supervisor restarts it on the same port), one mainframe SIGKILL
(restarted on its ledger), and, where root may mount a tmpfs, the ledger's disk filled
for a few seconds. A client keeps tasks in flight the whole time; a submit that gets no
answer is retried with the same request id, one refused (`ledger-full`) is dropped and
remembered.

Afterwards, from the files and never from the mainframe's word (`check`):
- the ledger: every answered request is one task, every task is final, completed,
  and has exactly one final transition; every refused request ran nothing;
- the qubots' logs: no task completed by two executions (distinct qubot, attempt);
- every rolled recording: readable to its end by the replay reader, nothing skipped.
"""

from __future__ import annotations

import errno
import os
import re
import signal
import subprocess
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from qubot_fleet.bench import fleet_runner
from qubot_fleet.ops.launcher import Fleet
from qubot_fleet.progress import Progress, status_line

ATTACKS = ("qubot-kill", "router-blip", "mainframe-kill", "disk-full")
DISK_HOLD_S = 4.0
_COMPLETED = re.compile(r"task (\S+) attempt (\d+) completed")


@dataclass(frozen=True)
class Attack:
    at_s: float
    kind: str


@dataclass
class Check:
    name: str
    held: bool
    detail: str


@dataclass
class ChaosResult:
    seed: int
    minutes: float
    qubots: int
    attacks: Counter[str] = field(default_factory=Counter)
    skipped: list[str] = field(default_factory=list)  # attacks this machine cannot make
    submitted: int = 0
    refused: int = 0
    states: dict[str, int] = field(default_factory=dict)
    checks: list[Check] = field(default_factory=list)
    recordings: int = 0
    seconds: float = 0.0
    notes: list[str] = field(default_factory=list)

    @property
    def held(self) -> bool:
        return bool(self.checks) and all(c.held for c in self.checks)

    def to_json(self) -> dict[str, Any]:
        return {
            "seed": self.seed,
            "minutes": self.minutes,
            "qubots": self.qubots,
            "attacks": dict(self.attacks),
            "skipped": self.skipped,
            "submitted": self.submitted,
            "refused": self.refused,
            "states": self.states,
            "recordings": self.recordings,
            "seconds": round(self.seconds, 1),
            "checks": [c.__dict__ for c in self.checks],
            "held": self.held,
            "notes": self.notes[:50],
        }


def schedule(seed: int, minutes: float, kill_every_s: float = 8.0, disk: bool = True) -> list[Attack]:
    """The attacks of a run, in time order: a pure function of its arguments."""
    rng = np.random.default_rng(seed)
    span = minutes * 60.0
    out = [Attack(float(t), "qubot-kill") for t in np.arange(kill_every_s, span - 5.0, kill_every_s)]
    blips = max(1, int(minutes // 3) + 1)
    out += [Attack(float(t), "router-blip") for t in rng.uniform(0.15 * span, 0.9 * span, size=blips)]
    out.append(Attack(float(rng.uniform(0.45, 0.6) * span), "mainframe-kill"))
    if disk:
        out.append(Attack(float(rng.uniform(0.25, 0.35) * span), "disk-full"))
    return sorted(out, key=lambda a: a.at_s)


def _mount_tmpfs(folder: Path, size: str = "64m") -> bool:
    if os.geteuid() != 0:
        return False
    folder.mkdir(parents=True, exist_ok=True)
    res = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(folder)], capture_output=True)
    return res.returncode == 0


def _fill(path: Path) -> None:
    """Write until the device says ENOSPC."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
    try:
        while True:
            os.write(fd, b"\0" * 65536)
    except OSError as exc:
        if exc.errno != errno.ENOSPC:
            raise
    finally:
        os.close(fd)


def run_chaos(
    seed: int,
    minutes: float,
    run_dir: Path,
    n_qubots: int = 4,
    rate: float = 10.0,
    concurrency: int | None = None,
    progress: Progress | None = None,
) -> ChaosResult:
    from qubot_fleet.contract import messages as m
    from qubot_fleet.contract.keys import Keys
    from qubot_fleet.mesh import rpc
    from qubot_fleet.mesh.session import MeshOptions, open_session
    from qubot_fleet.world.grid import load_world

    say = status_line(progress)
    result = ChaosResult(seed, minutes, n_qubots)
    disk = run_dir / "disk"
    mounted = _mount_tmpfs(disk)
    if not mounted:
        result.skipped.append("disk-full (needs root to mount a tmpfs)")
    attacks = schedule(seed, minutes, disk=mounted)
    world = load_world("rooms_with_corridor")
    db = (disk if mounted else run_dir) / "fleet.db"
    split = max(15, int(minutes * 60 / 5))
    plan = fleet_runner.bench_plan(
        "chaos",
        n_qubots,
        run_dir,
        fleet=f"chaos{seed}",
        db=db,
        record=run_dir / "chaos.mcap",
        rate=rate,
        seed=seed,
        extra_mainframe=["--max-attempts", "50", "--split-duration", f"{split}s"],
    )
    endpoint, keys = plan.endpoint, Keys(plan.fleet)
    rng = np.random.default_rng(seed + 1)
    free = list(world.free_cells())
    conc = concurrency or 2 * n_qubots
    answered: dict[str, str] = {}  # request id -> task id
    refused_ids: list[str] = []
    try:
        with fleet_runner.bench_fleet(plan, world, run_dir / "logs", **fleet_runner.RESTART_AT_ONCE) as fl:
            names = fleet_runner.qubot_specs(c.spec for c in fl.children)
            fleet_runner.start_fleet(fl, 300.0)
            with open_session(MeshOptions(mode="peer", connect=[endpoint])) as session:
                in_flight: dict[str, str] = {}  # task id -> request id
                pending: list[str] = []  # request ids to (re)submit
                n = 0
                t0 = time.monotonic()
                todo = list(attacks)
                filled_until = 0.0
                resume_at = 0.0
                next_poll = t0
                while True:
                    now = time.monotonic() - t0
                    running = now < minutes * 60.0
                    while running and len(in_flight) + len(pending) < conc:
                        pending.append(f"chaos-{seed}-{n}")
                        n += 1
                    for rid in list(pending) if time.monotonic() >= resume_at else []:
                        goal = free[int(rng.integers(0, len(free)))]
                        req = m.TaskRequest(
                            request_id=rid, kind="navigate", params={"goal": [int(goal[0]), int(goal[1])]}
                        )
                        try:
                            rec = rpc.call(session, keys.mainframe_submit, m.TaskRecord, req, timeout=3.0)
                        except rpc.RequestError as exc:
                            if exc.error == "ledger-full":  # dropped (it never runs); wait before the next
                                refused_ids.append(rid)
                                pending.remove(rid)
                                resume_at = time.monotonic() + 0.5
                                break
                            result.notes.append(f"submit {rid}: {exc.error}")
                            break
                        except rpc.NoReply:
                            break  # the mainframe is away: the same request id is sent again later
                        answered[rid] = rec.task_id
                        in_flight[rec.task_id] = rid
                        pending.remove(rid)
                    if time.monotonic() >= next_poll:
                        next_poll = time.monotonic() + 1.0
                        for tid in list(in_flight):
                            try:
                                if (
                                    rpc.call(session, keys.mainframe_task(tid), m.TaskRecord, timeout=2.0).state
                                    in m.FINAL_STATES
                                ):
                                    del in_flight[tid]
                            except (rpc.NoReply, rpc.RequestError):
                                break
                        say(
                            f"{now:.0f} s: {len(answered)} submitted, {len(in_flight)} in flight, attacks {dict(result.attacks)}"
                        )
                    while todo and todo[0].at_s <= now and running:
                        _attack(todo.pop(0), fl, names, rng, disk, result)
                        if result.attacks["disk-full"] and not filled_until:
                            filled_until = time.monotonic() + DISK_HOLD_S
                    if filled_until and time.monotonic() >= filled_until > 0:
                        (disk / "filler").unlink(missing_ok=True)
                        filled_until = -1.0
                    for note in fl.poll():
                        if "restarted" in note:
                            result.notes.append(note)
                    if not running and not in_flight and not pending:
                        break
                    if now > minutes * 60.0 + 180.0:
                        result.notes.append(f"gave up with {len(in_flight)} tasks in flight")
                        break
                    time.sleep(0.05)  # the client's pace, not a synchronisation
                result.seconds = time.monotonic() - t0
            say("stopping the fleet")
            fl.stop(order=[*names, "mainframe", "router"])
        result.submitted, result.refused = len(answered), len(refused_ids)
        check(result, db, run_dir, answered, refused_ids)
    finally:
        if mounted:
            subprocess.run(["umount", "-l", str(disk)], capture_output=True)
    return result


def _attack(a: Attack, fl: Fleet, names: list[str], rng: Any, disk: Path, result: ChaosResult) -> None:
    if a.kind == "qubot-kill":
        alive = [q for q in names if fl.child(q).alive()]
        if not alive:
            return
        victim = fl.child(alive[int(rng.integers(0, len(alive)))])
    elif a.kind == "router-blip":
        victim = fl.child("router")
    elif a.kind == "mainframe-kill":
        victim = fl.child("mainframe")
    else:
        _fill(disk / "filler")
        result.attacks[a.kind] += 1
        return
    try:
        os.kill(victim.pid or 0, signal.SIGKILL)
        result.attacks[a.kind] += 1
    except ProcessLookupError:
        pass


def check(result: ChaosResult, db: Path, run_dir: Path, answered: dict[str, str], refused: list[str]) -> None:
    """The run's checks, from the ledger, the qubots' logs and the recordings."""
    from qubot_fleet.contract.messages import FINAL_STATES
    from qubot_fleet.nodes.mainframe.ledger import Ledger
    from qubot_fleet.recording.reader import Recording, ReplayError

    with Ledger(db) as ledger:
        records = {r.request_id: r for r in ledger.load()}
    tasks = [records.get(rid) for rid in answered]
    missing = [rid for rid, rec in zip(answered, tasks) if rec is None or rec.task_id != answered[rid]]
    states = Counter(rec.state if rec is not None else "missing" for rec in tasks)
    result.states = dict(states)
    finals = [rec for rec in tasks if rec is not None]
    twice_final = [r.task_id for r in finals if sum(t.state in FINAL_STATES for t in r.history) != 1]
    # a navigate task may fail with its reason (the traffic rules' bounded wait), never otherwise
    waited = [r for r in finals if r.state == "failed" and (r.error or "").startswith("no progress towards")]
    not_done = [f"{r.task_id} {r.state}" for r in finals if r.state != "completed" and r not in waited]
    ran_refused = [f"{r.task_id} {r.state}" for rid in refused if (r := records.get(rid)) is not None and r.attempts]
    result.checks += [
        Check("every answered request is one task in the ledger", not missing, f"{len(missing)} missing"),
        Check(
            "every task completed, or failed waiting for a cell (with why)",
            not not_done,
            ", ".join(not_done[:5]) or f"{states.get('completed', 0)} completed, {len(waited)} failed waiting",
        ),
        Check(
            "every task ended exactly once (one final transition)", not twice_final, ", ".join(twice_final[:5]) or "yes"
        ),
        Check("no refused submit ran", not ran_refused, ", ".join(ran_refused[:5]) or f"{len(refused)} refused"),
    ]
    runs: dict[str, set[tuple[str, str]]] = {}
    for log in sorted((run_dir / "logs").glob("q*.log")):
        for match in _COMPLETED.finditer(log.read_text(errors="replace")):
            runs.setdefault(match.group(1), set()).add((log.stem, match.group(2)))
    twice = [f"{t} {sorted(e)}" for t, e in runs.items() if len(e) > 1]
    result.checks.append(
        Check(
            "no task completed by two executions (qubot logs)",
            not twice,
            ", ".join(twice[:3]) or f"{len(runs)} tasks, one each",
        )
    )
    bad: list[str] = []
    files = sorted(run_dir.glob("chaos*.mcap"))
    for path in files:
        try:
            with Recording(str(path)) as rec:
                sum(1 for _ in rec.messages(ordered=False))
                if rec.skipped_line():
                    bad.append(f"{path.name}: {rec.skipped_line()}")
        except ReplayError as exc:
            bad.append(str(exc))
    result.recordings = len(files)
    result.checks.append(
        Check(
            "every rolled recording reads to its end",
            bool(files) and not bad,
            "; ".join(bad[:3]) or f"{len(files)} files",
        )
    )
