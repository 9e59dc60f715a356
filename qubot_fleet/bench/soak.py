"""Soak: a fleet runs many tasks while qubots are SIGKILLed on a schedule.

The fleet is what `qubot-fleet launch` starts (router, mainframe with ledger and
recording, N qubots as clients; launcher `Fleet` + `plan_processes`), supervised with
restart on failure, so a killed qubot comes back (with a new process, `seq` from 0).
This process, a client, keeps `concurrency` navigate tasks in flight until `tasks`
have been submitted, and every `kill_every` seconds SIGKILLs one qubot, preferring one
that holds a task, so the kill costs an attempt; only qubots that have been up for a whole
period are chosen, so a restarted qubot gets its chance to finish something.

What it measures, all from the wire and the files, never from the mainframe's word:
- lost: a submitted task that is not `completed` at the end (failed past its attempts,
  never final, or missing from the mainframe's list). Must be 0.
- run twice: a task completed by more than one (qubot, attempt) execution, from the
  qubots' own TaskEvents. Must be 0.
- mainframe memory: its RSS sampled every `sample_s` seconds (start, end, peak, the
  slope of a least-squares line through the second half, MB per 1000 tasks).
- recorder loss: TaskEvents this client heard that are missing from the recording
  (the mainframe's MCAP, read after it is closed), against all it heard.
"""

from __future__ import annotations

import json
import os
import queue
import signal
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from qubot_fleet.bench import fleet_runner
from qubot_fleet.bench.measure import rss_bytes
from qubot_fleet.contract.messages import FINAL_STATES, HELD_STATES
from qubot_fleet.progress import Progress, status_line


@dataclass
class SoakResult:
    qubots: int
    tasks: int
    kill_every_s: float
    seconds: float = 0.0
    start_seconds: float = 0.0
    submitted: int = 0
    states: dict[str, int] = field(default_factory=dict)
    lost: list[str] = field(default_factory=list)
    run_twice: list[str] = field(default_factory=list)
    kills: int = 0
    kills_holding: int = 0
    restarts: int = 0
    attempts: dict[int, int] = field(default_factory=dict)  # attempts -> tasks
    memory: list[tuple[float, int, float]] = field(default_factory=list)  # (s, tasks done, RSS MB)
    events_heard: int = 0
    events_recorded: int = 0
    events_missing: int = 0
    recorder: dict[str, Any] = field(default_factory=dict)
    rejected: dict[str, int] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    @property
    def completed(self) -> int:
        return self.states.get("completed", 0)

    def memory_summary(self) -> dict[str, float]:
        if not self.memory:
            return {}
        mb = [x[2] for x in self.memory]
        half = self.memory[len(self.memory) // 2 :]
        slope = float("nan")
        if len(half) >= 3 and half[-1][1] > half[0][1]:
            done = np.array([x[1] for x in half], dtype=float)
            slope = float(np.polyfit(done, np.array([x[2] for x in half]), 1)[0] * 1000.0)
        return {"start_mb": mb[0], "end_mb": mb[-1], "peak_mb": max(mb), "mb_per_1000_tasks": slope}

    def to_json(self) -> dict[str, Any]:
        return {
            "qubots": self.qubots,
            "tasks": self.tasks,
            "kill_every_s": self.kill_every_s,
            "seconds": round(self.seconds, 1),
            "start_seconds": round(self.start_seconds, 1),
            "submitted": self.submitted,
            "states": self.states,
            "lost": len(self.lost),
            "lost_tasks": self.lost[:20],
            "run_twice": len(self.run_twice),
            "run_twice_tasks": self.run_twice[:20],
            "kills": self.kills,
            "kills_holding_a_task": self.kills_holding,
            "restarts": self.restarts,
            "attempts": {str(k): v for k, v in sorted(self.attempts.items())},
            "memory": self.memory_summary(),
            "memory_series": self.memory,
            "recorder": {
                "events_heard": self.events_heard,
                "events_recorded": self.events_recorded,
                "events_missing": self.events_missing,
                **self.recorder,
            },
            "mainframe_rejected": self.rejected,
            "notes": self.notes,
        }


def _event_id(obj: dict[str, Any]) -> tuple[Any, ...] | None:
    keys = ("qubot", "task_id", "attempt", "event", "seq", "stamp_ns")
    if all(k in obj for k in keys):
        return tuple(obj[k] for k in keys)
    return None


def recorded_events(paths: list[str]) -> set[tuple[Any, ...]]:
    """Every TaskEvent in the recording (all files of a split recording)."""
    from qubot_fleet.recording.reader import Recording

    out: set[tuple[Any, ...]] = set()
    for path in paths:
        if not os.path.exists(path):
            continue
        with Recording(path) as rec:
            for item in rec.messages(lambda ch: ch.topic.endswith("/event"), ordered=False):
                obj = item.decoded()
                ident = _event_id(obj) if isinstance(obj, dict) else None
                if ident is not None:
                    out.add(ident)
    return out


def run_soak(
    n_qubots: int,
    n_tasks: int,
    kill_every: float,
    run_dir: Path,
    rate: float = 10.0,
    concurrency: int | None = None,
    world_name: str = "rooms_with_corridor",
    seed: int = 0,
    task_timeout: float = 300.0,
    sample_s: float = 5.0,
    ready_timeout: float = 300.0,
    max_attempts: int = 3,
    progress: Progress | None = None,
) -> SoakResult:
    from qubot_fleet.contract import messages as m
    from qubot_fleet.contract.codec import DecodeError, decode
    from qubot_fleet.contract.keys import Keys
    from qubot_fleet.mesh import rpc
    from qubot_fleet.mesh.session import MeshOptions, open_session
    from qubot_fleet.world.grid import load_world

    say = status_line(progress)
    world = load_world(world_name)
    tag = fleet_runner.run_tag()
    plan = fleet_runner.bench_plan(
        "soak",
        n_qubots,
        run_dir,
        world_name,
        tag=tag,
        rate=rate,
        seed=seed,
        extra_mainframe=["--max-attempts", str(max_attempts)],
    )
    endpoint, keys = plan.endpoint, Keys(plan.fleet)
    conc = concurrency or 2 * n_qubots
    result = SoakResult(qubots=n_qubots, tasks=n_tasks, kill_every_s=kill_every)
    rng = np.random.default_rng(seed)
    free = list(world.free_cells())
    goals = [free[int(i)] for i in rng.integers(0, len(free), size=n_tasks)]

    with fleet_runner.bench_fleet(plan, world, run_dir / "logs", **fleet_runner.RESTART_AT_ONCE) as fl:
        names = fleet_runner.qubot_specs(c.spec for c in fl.children)
        result.start_seconds = fleet_runner.start_fleet(fl, ready_timeout, say)
        inbox: queue.SimpleQueue = queue.SimpleQueue()
        heard_events: set[tuple[Any, ...]] = set()
        completions: dict[str, set[tuple[str, int]]] = {}
        records: dict[str, m.TaskRecord] = {}
        mf_state: list[m.MainframeState] = []
        with open_session(MeshOptions(mode="peer", connect=[endpoint])) as session:
            # zenoh threads only hand samples over; this thread decodes them
            subs = [
                session.declare_subscriber(k, (lambda kind: lambda s: inbox.put((kind, s.payload.to_bytes())))(kind))
                for kind, k in (
                    ("event", keys.all_events),
                    ("record", keys.all_tasks),
                    ("mainframe", keys.mainframe_state),
                )
            ]

            def drain(timeout: float) -> None:
                try:
                    kind, raw = inbox.get(timeout=timeout)
                except queue.Empty:
                    return
                while True:
                    try:
                        if kind == "event":
                            ev = decode(raw, m.TaskEvent)
                            ident = _event_id(json.loads(raw))
                            if ident is not None:
                                heard_events.add(ident)
                            if ev.event == "completed":
                                completions.setdefault(ev.task_id, set()).add((ev.qubot, ev.attempt))
                        elif kind == "record":
                            rec = decode(raw, m.TaskRecord)
                            old = records.get(rec.task_id)
                            if old is None or rec.updated_ns >= old.updated_ns:
                                records[rec.task_id] = rec
                        else:
                            mf_state[:] = [decode(raw, m.MainframeState)]
                    except (DecodeError, ValueError):
                        pass
                    try:
                        kind, raw = inbox.get_nowait()
                    except queue.Empty:
                        return

            deadline = time.monotonic() + 60
            while time.monotonic() < deadline and not (mf_state and len(mf_state[0].qubots) >= n_qubots):
                drain(0.5)
            ids: list[str] = []
            in_flight: set[str] = set()
            t_start = time.monotonic()
            next_kill = t_start + kill_every
            next_sample = t_start
            mainframe_pid = fl.child("mainframe").pid or 0
            while len(ids) < n_tasks or in_flight:
                while len(ids) < n_tasks and len(in_flight) < conc:
                    goal = goals[len(ids)]
                    req = m.TaskRequest(
                        request_id=f"soak-{tag}-{len(ids)}",
                        kind="navigate",
                        params={"goal": [int(goal[0]), int(goal[1])]},
                    )
                    try:
                        rec = rpc.call(session, keys.mainframe_submit, m.TaskRecord, req, timeout=10.0)
                    except (rpc.NoReply, rpc.RequestError) as exc:
                        result.notes.append(f"submit {req.request_id} failed: {exc}; retrying")
                        break  # the same request_id is retried next round: idempotent
                    ids.append(rec.task_id)
                    in_flight.add(rec.task_id)
                drain(0.05)
                for tid in list(in_flight):
                    held_rec = records.get(tid)
                    if held_rec is not None and held_rec.state in FINAL_STATES:
                        in_flight.discard(tid)
                now = time.monotonic()
                if now - t_start > task_timeout + n_tasks * 10:
                    result.notes.append(f"gave up waiting with {len(in_flight)} tasks in flight")
                    break
                for note in fl.poll():
                    if "restarted" in note:
                        result.restarts += 1
                if kill_every > 0 and now >= next_kill and in_flight:
                    next_kill = now + kill_every
                    # only qubots up for a whole period: a restarted one gets the chance to finish
                    # something, or a fast schedule would kill one task's every attempt
                    up = {q for q in names if fl.child(q).alive() and now - fl.child(q).started_at >= kill_every}
                    holding = sorted({r.qubot for r in records.values() if r.state in HELD_STATES and r.qubot in up})
                    alive = sorted(up)
                    pool = holding or alive
                    if pool:
                        victim = pool[int(rng.integers(0, len(pool)))]
                        try:
                            os.kill(fl.child(victim).pid or 0, signal.SIGKILL)
                            result.kills += 1
                            result.kills_holding += bool(holding)
                        except ProcessLookupError:
                            pass
                if now >= next_sample:
                    next_sample = now + sample_s
                    for tid in sorted(in_flight):  # a missed record sample must not stall the run
                        try:
                            records[tid] = rpc.call(session, keys.mainframe_task(tid), m.TaskRecord, timeout=5.0)
                        except (rpc.NoReply, rpc.RequestError):
                            pass
                    done = sum(1 for t in ids if records.get(t) is not None and records[t].state in FINAL_STATES)
                    result.memory.append((round(now - t_start, 1), done, round(rss_bytes(mainframe_pid) / 2**20, 1)))
                    say(
                        f"{done}/{n_tasks} done, {len(in_flight)} in flight, {result.kills} kills, "
                        f"mainframe {result.memory[-1][2]:.0f} MB"
                    )
            result.seconds = time.monotonic() - t_start
            result.submitted = len(ids)
            # the records as the mainframe holds them now (a missed sample must not count as a loss)
            held: dict[str, m.TaskRecord] = {}
            for tid in ids:  # one by one: the whole list of a long soak outgrows one payload
                try:
                    held[tid] = rpc.call(session, keys.mainframe_task(tid), m.TaskRecord, timeout=10.0)
                except (rpc.NoReply, rpc.RequestError) as exc:
                    result.notes.append(f"{tid}: not answered at the end ({exc})")
            time.sleep(1.0)  # events still on their way to us
            drain(0.1)
            if mf_state:
                result.recorder = {k: v for k, v in mf_state[0].recorder.items() if isinstance(v, (int, float))}
                result.rejected = dict(mf_state[0].rejected)
            for sub in subs:
                sub.undeclare()
        for tid in ids:
            last = held.get(tid)
            state = last.state if last is not None else "missing"
            result.states[state] = result.states.get(state, 0) + 1
            if state != "completed":
                result.lost.append(f"{tid}: {state}" + (f" ({last.error})" if last is not None and last.error else ""))
            if last is not None:
                result.attempts[last.attempts] = result.attempts.get(last.attempts, 0) + 1
            if len(completions.get(tid, ())) > 1:
                result.run_twice.append(f"{tid}: {sorted(completions[tid])}")
        say("stopping the fleet")
        fl.stop(order=[*names, "mainframe", "router"])
    paths = sorted(str(p) for p in run_dir.glob(f"soak-{tag}*.mcap"))
    recorded = recorded_events(paths)
    result.events_heard = len(heard_events)
    result.events_recorded = len(recorded)
    result.events_missing = len(heard_events - recorded)
    return result


SUMMARY_HEADERS = ("soak", "value")


def detail_lines(r: SoakResult) -> list[str]:
    """What went wrong, by name: notes, the tasks lost and those run twice (ten of each)."""
    lines = [f"note: {note}" for note in r.notes[:10]]
    if r.lost:
        lines.append("lost: " + "; ".join(r.lost[:10]))
    if r.run_twice:
        lines.append("run twice: " + "; ".join(r.run_twice[:10]))
    return lines


def summary_rows(r: SoakResult) -> list[tuple[str, object]]:
    """The soak's figures under SUMMARY_HEADERS, one per row."""
    mem = r.memory_summary()
    rows = [
        ("qubots / tasks / kill every", f"{r.qubots} / {r.tasks} / {r.kill_every_s:g} s"),
        ("run time", f"{r.seconds:.0f} s (fleet start {r.start_seconds:.0f} s)"),
        ("tasks completed", f"{r.completed} of {r.submitted}"),
        ("tasks lost (must be 0)", len(r.lost)),
        ("tasks run twice (must be 0)", len(r.run_twice)),
        ("qubots SIGKILLed (holding a task)", f"{r.kills} ({r.kills_holding}); restarted {r.restarts}"),
        ("attempts per task", ", ".join(f"{k}: {v}" for k, v in sorted(r.attempts.items()))),
        (
            "mainframe RSS start / end / peak",
            f"{mem.get('start_mb', float('nan')):.0f} / {mem.get('end_mb', float('nan')):.0f}"
            f" / {mem.get('peak_mb', float('nan')):.0f} MB",
        ),
        ("mainframe RSS slope (2nd half)", f"{mem.get('mb_per_1000_tasks', float('nan')):.2f} MB per 1000 tasks"),
        (
            "recorder: task events heard / recorded / missing",
            f"{r.events_heard} / {r.events_recorded} / {r.events_missing}",
        ),
    ]
    return rows


def plot(r: SoakResult, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot([x[0] for x in r.memory], [x[2] for x in r.memory], marker=".", label="mainframe RSS")
    ax.set_xlabel("seconds")
    ax.set_ylabel("MB")
    ax2 = ax.twinx()
    ax2.plot([x[0] for x in r.memory], [x[1] for x in r.memory], color="tab:green", alpha=0.6, label="tasks done")
    ax2.set_ylabel("tasks done")
    ax.set_title(f"soak: {r.qubots} qubots, {r.tasks} tasks, a qubot SIGKILLed every {r.kill_every_s:g} s")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
