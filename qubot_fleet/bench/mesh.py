"""`bench mesh`: a multi-host fleet on zenoh's routers: cross-host dispatch, recorded loss,
router CPU, a partition; on clean links, or shaped ones, or both in one command.

The fleet is `bench.mesh_fleet` (hosts as namespaces, a router each, the mainframe on
host 0). Phases: (1) `navigate` tasks to random free cells in a closed loop (at most
`concurrency` in flight); submit-to-assigned is split by where the winner runs (host 0
or another host); (2) the last host is cut off the switch while its qubots hold tasks
(`bench.mesh_partition`). Recorded loss is read from the MCAP file: QubotState seqs
missing between each qubot's first and last recorded one. The tables are
`bench.mesh_report`.
"""

from __future__ import annotations

import queue
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from qubot_fleet.bench.faultlab.shaping import Shaping
from qubot_fleet.bench.fleet import read_states
from qubot_fleet.bench.measure import CpuMeter
from qubot_fleet.bench.mesh_fleet import Watch, mesh_fleet
from qubot_fleet.bench.mesh_partition import Partition, cut_and_heal
from qubot_fleet.contract.messages import FINAL_STATES
from qubot_fleet.progress import Progress, status_line


@dataclass
class MeshRun:
    hosts: int
    qubots_per_host: int
    tasks: int
    netem: str | None
    concurrency: int = 0
    shaping: Shaping | None = None
    seconds: float = 0.0
    local_ms: list[float] = field(default_factory=list)  # submit -> assigned, winner on host 0
    cross_ms: list[float] = field(default_factory=list)  # winner on another host
    states: dict[str, int] = field(default_factory=dict)
    router_cpu: list[float] = field(default_factory=list)
    shaper_cpu: list[float] = field(default_factory=list)  # hosts 1.. when shaped
    mainframe_cpu: float = 0.0
    recorded: int = 0
    gaps: int = 0  # missing seqs before the partition (loss on a connected mesh)
    gaps_partition: int = 0  # missing seqs from the cut on (the cut host's states, expected)
    cut_ns: int | None = None
    partition: Partition | None = None

    @property
    def links(self) -> str:
        if self.shaping is not None:
            return self.shaping.label()
        return f"netem {self.netem}" if self.netem else "clean"


def run_mesh_series(
    hosts: int,
    qubots_per_host: int,
    n_tasks: int,
    run_dir: Path,
    shaping: Shaping | None = None,
    clean_too: bool = False,
    progress: Progress | None = None,
    rate: float = 10.0,
    netem: str | None = None,
    partition: bool = True,
    seed: int = 0,
    world_name: str = "rooms_with_corridor",
    concurrency: int | None = None,
) -> list[MeshRun]:
    """One run (shaped when `shaping`), or a clean run then the same shaped (`clean_too`):
    each with its own namespaces, processes and files (`run_dir/clean`, `run_dir/shaped`)."""
    say = status_line(progress)
    plan: list[Shaping | None] = [None, shaping] if clean_too and shaping is not None else [shaping]
    runs = []
    for k, s in enumerate(plan):
        where = run_dir / ("shaped" if s is not None else "clean") if len(plan) > 1 else run_dir

        def tell(done: int | None = None, total: int | None = None, *, text: str | None = None, k: int = k) -> None:
            if text is not None:
                say(f"run {k + 1}/{len(plan)}: {text}" if len(plan) > 1 else text)

        runs.append(
            run_mesh(
                hosts,
                qubots_per_host,
                n_tasks,
                where,
                rate=rate,
                netem=netem,
                partition=partition,
                seed=seed,
                world_name=world_name,
                progress=tell,
                concurrency=concurrency,
                shaping=s,
            )
        )
    return runs


def run_mesh(
    hosts: int,
    qubots_per_host: int,
    n_tasks: int,
    run_dir: Path,
    rate: float = 10.0,
    netem: str | None = None,
    partition: bool = True,
    seed: int = 0,
    world_name: str = "rooms_with_corridor",
    ready_timeout: float = 300.0,
    progress: Progress | None = None,
    concurrency: int | None = None,
    shaping: Shaping | None = None,
) -> MeshRun:
    from qubot_fleet.contract import messages as m
    from qubot_fleet.contract.codec import DecodeError, decode
    from qubot_fleet.mesh import rpc
    from qubot_fleet.mesh.session import open_session
    from qubot_fleet.world.grid import load_world

    say = status_line(progress)
    world = load_world(world_name)
    n = hosts * qubots_per_host
    result = MeshRun(hosts, qubots_per_host, n_tasks, netem, concurrency=concurrency or n, shaping=shaping)
    rng = np.random.default_rng(seed)
    free = list(world.free_cells())
    with mesh_fleet(hosts, qubots_per_host, run_dir, rate, netem, seed, world_name, ready_timeout, say, shaping) as mf:
        net, sup, host_of, keys, tag, plan = mf.net, mf.sup, mf.host_of, mf.keys, mf.tag, mf.plan
        routers = [sup.child(f"router-h{i}") for i in range(hosts)]
        watch = Watch()
        with open_session(mf.client()) as session:
            sub = session.declare_subscriber(keys.all_tasks, watch.put)
            live: queue.SimpleQueue[bytes] = queue.SimpleQueue()
            states = session.declare_subscriber(keys.mainframe_state, lambda s: live.put(s.payload.to_bytes()))

            def mainframe_state(timeout: float = 3.0) -> m.MainframeState | None:
                deadline = time.monotonic() + timeout
                while time.monotonic() < deadline:
                    try:
                        return decode(live.get(timeout=0.5), m.MainframeState)
                    except (queue.Empty, DecodeError):
                        continue
                return None

            deadline = time.monotonic() + 60
            while time.monotonic() < deadline:  # every qubot, on every host, seen by the mainframe
                st = mainframe_state()
                if st is not None and len(st.qubots) >= n:
                    break
            shapers = [CpuMeter(sup.child(s).pid or 0) for s in mf.shapers]
            meters = [CpuMeter(r.pid or 0) for r in routers] + shapers + [CpuMeter(sup.child("mainframe").pid or 0)]
            for meter in meters:
                meter.start()

            def submit(i: int) -> str | None:
                """The task id; None when three tries (same request_id: idempotent) got no answer
                (no reply, or the router's timeout error when the mainframe was too slow)."""
                goal = free[int(rng.integers(0, len(free)))]
                req = m.TaskRequest(
                    request_id=f"mesh-{tag}-{i}", kind="navigate", params={"goal": [int(goal[0]), int(goal[1])]}
                )
                for _ in range(3):
                    try:
                        return str(rpc.call(session, keys.mainframe_submit, m.TaskRecord, req, timeout=10.0).task_id)
                    except (rpc.NoReply, rpc.RequestError) as exc:
                        say(f"no answer to submit {i} ({exc or 'no reply'}); again")
                return None

            submitted_ns: dict[str, int] = {}
            in_flight: set[str] = set()
            t0 = time.monotonic()
            last = 0.0
            asked = 0
            while asked < n_tasks or in_flight:
                while asked < n_tasks and len(in_flight) < (concurrency or n):
                    ns = time.time_ns()
                    tid = submit(asked)
                    asked += 1
                    if tid is None:
                        result.states["unsubmitted"] = result.states.get("unsubmitted", 0) + 1
                        continue
                    submitted_ns[tid] = ns
                    in_flight.add(tid)
                watch.drain(0.05)
                for tid in list(in_flight):
                    rec = watch.latest.get(tid)
                    if (rec is not None and rec.state in FINAL_STATES) or time.time_ns() - submitted_ns[tid] > 60e9:
                        in_flight.discard(tid)
                if time.monotonic() - last > 0.5:
                    last = time.monotonic()
                    say(f"{asked - len(in_flight)}/{n_tasks} tasks done, {len(in_flight)} in flight")
            result.seconds = time.monotonic() - t0
            cpu = [meter.stop() for meter in meters]
            result.router_cpu, result.mainframe_cpu = cpu[:hosts], cpu[-1]
            result.shaper_cpu = cpu[hosts:-1]
            for tid, ns in submitted_ns.items():
                rec = watch.latest.get(tid)
                state = rec.state if rec is not None else "lost"
                result.states[state] = result.states.get(state, 0) + 1
                if tid in watch.first_assigned:
                    ans, qid = watch.first_assigned[tid]
                    (result.cross_ms if host_of.get(qid, 0) != 0 else result.local_ms).append((ans - ns) / 1e6)
            if partition and hosts > 1:
                result.cut_ns = time.time_ns()  # states logged after this are not counted as loss
                result.partition = cut_and_heal(net, hosts - 1, n, host_of, watch, submit, mainframe_state, say)
            sub.undeclare()
            states.undeclare()
    recorded = read_states(plan.record, plan.fleet) if plan.record and plan.record.exists() else {}
    for rows in recorded.values():
        result.recorded += len({s for s, _p, _l in rows})
        before = {s for s, _p, log_ns in rows if result.cut_ns is None or log_ns < result.cut_ns}
        every = {s for s, _p, _l in rows}
        result.gaps += _gaps(before)
        result.gaps_partition += _gaps(every) - _gaps(before)
    return result


def _gaps(seqs: set[int]) -> int:
    return max(seqs) - min(seqs) + 1 - len(seqs) if seqs else 0
