"""One learner process of `experiment cooperative`: learns a world and shares its tables.

Why its own process: the experiment measures cooperation across real process and mesh
boundaries, as qubots would do it.  Each worker runs `--sync-every` episodes of its own
learner (one seed), then sends every table the learner keeps (V and the amplitudes for
QRL, Q for the classical rules) to every peer as a QcommMessage on
`qcomm/<me>/<peer>/coop`, waits for all peers' tables of the same round, and adopts the
merge (`learning.cooperation`: values averaged, amplitudes averaged as probabilities |C_a|^2 and
renormalised).  Every worker computes the same merge, so they all hold the same shared
table; each checks whether its greedy policy is optimal and reports to the coordinator
on `qcomm/<me>/<coordinator>/coop.report`.  A worker republishes its last table while it
waits, so a sample lost while links come up costs a delay, not a deadlock.
"""

from __future__ import annotations

import logging
import queue
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from qubot_fleet.contract import messages as m
from qubot_fleet.contract.codec import DecodeError, decode
from qubot_fleet.contract.keys import Keys
from qubot_fleet.learning.cooperation import merge_tables, tables_of
from qubot_fleet.learning.learners import Learner, make_learner
from qubot_fleet.learning.train import DEFAULT_MAX_STEPS, greedy_lengths
from qubot_fleet.mesh.rpc import publish
from qubot_fleet.mesh.session import MeshOptions, open_session
from qubot_fleet.nodes.lifecycle import StopFlag, init_zenoh_logging
from qubot_fleet.world.grid import World, load_world
from qubot_fleet.world.rewards import DEFAULT_REWARDS, Rewards

log = logging.getLogger("qubot_fleet.coop")


@dataclass
class WorkerConfig:
    worker_id: str
    peers: list[str]
    coordinator: str
    fleet: str
    world: str
    algorithm: str
    alpha: float
    seed: int
    sync_every: int
    max_episodes: int


def episode(
    world: World,
    learner: Learner,
    start: int,
    goal: int,
    rewards: Rewards = DEFAULT_REWARDS,
    max_steps: int = DEFAULT_MAX_STEPS,
) -> int:
    """One episode of the learner's single seed through the public Learner interface
    (act, update), as `learning.train` runs them; returns its steps."""
    idx = np.zeros(1, dtype=np.int64)
    learner.begin_episode(idx)
    s = np.array([start])
    for step in range(1, max_steps + 1):
        a = learner.act(idx, s)
        s2 = world.transitions[s, a]
        done = s2 == goal
        r = np.where(done, rewards.goal, np.where(world.moved[s, a], rewards.step, rewards.blocked))
        learner.update(idx, s, a, r, s2, done)
        if bool(done[0]):
            return step
        s = s2
    return max_steps


def adopt(learner: Learner, tables: dict[str, np.ndarray]) -> None:
    for name, table in tables.items():
        getattr(learner, name)[0] = table


def run_worker(cfg: WorkerConfig, mesh: MeshOptions, stop: StopFlag) -> int:
    init_zenoh_logging()
    world = load_world(cfg.world)
    learner = make_learner(cfg.algorithm, world.n_states, 4, [cfg.seed], cfg.alpha)
    s0, g0 = world.index(world.start), world.index(world.goal)
    optimum = world.optimal_moves()
    keys = Keys(cfg.fleet)
    inbox: queue.Queue[bytes] = queue.Queue()
    got: dict[int, dict[str, dict[str, np.ndarray]]] = {}
    with open_session(mesh) as session:
        sub = session.declare_subscriber(
            f"{keys.base}/qcomm/*/{cfg.worker_id}/coop", lambda s: inbox.put(bytes(s.payload.to_bytes()))
        )
        print(f"coop {cfg.worker_id} ready", flush=True)
        episodes, rnd, seq, optimal = 0, 0, 0, False
        t0 = time.monotonic()

        def send(to: str, channel: str, body: dict[str, Any]) -> None:
            nonlocal seq
            publish(
                session,
                keys.qcomm(cfg.worker_id, to, channel),
                m.QcommMessage(
                    sender=cfg.worker_id,
                    receiver=to,
                    channel=channel,
                    session=f"coop-{cfg.fleet}",
                    seq=seq,
                    stamp_ns=m.now_ns(),
                    body=body,
                ),
            )
            seq += 1

        while not stop.is_set() and episodes < cfg.max_episodes and not optimal:
            for _ in range(cfg.sync_every):
                episode(world, learner, s0, g0)
                episodes += 1
            mine = tables_of(learner)
            body = {"round": rnd, "tables": {k: v.tolist() for k, v in mine.items()}}
            copies = {cfg.worker_id: mine}
            last_send = 0.0
            while set(copies) != {cfg.worker_id, *cfg.peers} and not stop.is_set():
                if time.monotonic() - last_send > 0.5:
                    for peer in cfg.peers:
                        send(peer, "coop", body)
                    last_send = time.monotonic()
                try:
                    msg = decode(inbox.get(timeout=0.05), m.QcommMessage)
                except queue.Empty:
                    pass
                except DecodeError as exc:
                    log.warning("rejected coop message: %s", exc)
                else:
                    r = int(msg.body.get("round", -1))
                    if r >= rnd and msg.sender in cfg.peers:
                        got.setdefault(r, {})[msg.sender] = {k: np.asarray(v) for k, v in msg.body["tables"].items()}
                copies.update(got.get(rnd, {}))
            for peer in cfg.peers:  # once more, for a peer that may still be waiting
                send(peer, "coop", body)
            got.pop(rnd, None)
            adopt(learner, merge_tables([copies[k] for k in sorted(copies)]))
            length = int(greedy_lengths(world, learner.greedy(), s0, g0)[0])
            optimal = length == optimum
            send(
                cfg.coordinator,
                "coop.report",
                {
                    "round": rnd,
                    "episodes": episodes,
                    "greedy_length": length,
                    "optimum": optimum,
                    "optimal": optimal,
                    "seconds": round(time.monotonic() - t0, 3),
                },
            )
            rnd += 1
        time.sleep(0.3)  # let the last tables and the report leave
        sub.undeclare()
    print(f"coop {cfg.worker_id} done after {episodes} episodes, shared policy optimal: {optimal}", flush=True)
    return 0
