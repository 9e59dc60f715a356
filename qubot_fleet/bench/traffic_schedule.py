"""What one ask costs the traffic schedule, against what the wire costs it anyway.

Why this yardstick: every ask reaches the mainframe as a TrafficRequest to decode and
leaves as a TrafficReply to encode, whatever the schedule does; if the schedule's own
work stays a small multiple of that codec round trip at 256 and 1,000 qubots, the
schedule is not what limits a mainframe. Qubots random-walk on an open map, each ask
wanting one neighbouring cell, with a report between asks, as on the mesh.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from qubot_fleet.contract.codec import decode, encode
from qubot_fleet.contract.traffic import TrafficReply, TrafficRequest
from qubot_fleet.nodes.traffic_wire import answer_to_wire, ask_from_wire, ask_to_wire
from qubot_fleet.traffic.protocol import Ask, Report
from qubot_fleet.traffic.schedule import TrafficSchedule
from qubot_fleet.world.grid import Cell, parse_map

__all__ = ["ScheduleCost", "schedule_cost"]


@dataclass(frozen=True)
class ScheduleCost:
    qubots: int
    asks: int
    ask_us_p50: float
    ask_us_p99: float
    codec_us_p50: float  # decode the request, encode the reply: the wire's own cost per ask
    granted: float  # share of asks granted

    @property
    def ratio(self) -> float:
        return self.ask_us_p50 / self.codec_us_p50 if self.codec_us_p50 else float("inf")


def _open_map(side: int) -> str:
    rows = ["." * side for _ in range(side)]
    rows[0] = "S" + rows[0][1:]
    rows[-1] = rows[-1][:-1] + "G"
    return "\n".join(rows) + "\n"


def schedule_cost(qubots: int, asks: int, seed: int = 0) -> ScheduleCost:
    side = max(8, int(np.ceil(np.sqrt(qubots * 4))))  # a quarter of the cells held
    world = parse_map(_open_map(side), f"open{side}")
    rng = np.random.default_rng(seed)
    free = world.free_cells()
    cells: list[Cell] = [free[int(i)] for i in rng.choice(len(free), qubots, replace=False)]
    schedule = TrafficSchedule(world)
    reports = [0] * qubots
    names = [f"q{i:04d}" for i in range(qubots)]
    for i in range(qubots):
        schedule.report(Report(names[i], 1, 0, cells[i]), 0)
    ask_ns, codec_ns, granted = [], [], 0
    now = 1
    for k in range(asks):
        i = int(rng.integers(qubots))
        options = world.neighbours(cells[i])
        want = options[int(rng.integers(len(options)))]
        reports[i] += 1
        ask = Ask(Report(names[i], 1, reports[i], cells[i], (), "busy", None, True), (want,))
        raw = encode(ask_to_wire(ask))
        t0 = time.perf_counter_ns()
        answer = schedule.ask(ask, now)
        t1 = time.perf_counter_ns()
        reply = encode(answer_to_wire(answer))
        ask_from_wire(decode(raw, TrafficRequest))
        t2 = time.perf_counter_ns()
        decode(reply, TrafficReply)
        ask_ns.append(t1 - t0)
        codec_ns.append(t2 - t1)
        if want in answer.granted:
            granted += 1
            cells[i] = want
            reports[i] += 1
            schedule.report(Report(names[i], 1, reports[i], want, (), "busy", None, True), now)
        now += 1_000_000 if k % qubots == 0 else 0
    a, c = np.array(ask_ns) / 1e3, np.array(codec_ns) / 1e3
    return ScheduleCost(
        qubots,
        asks,
        float(np.percentile(a, 50)),
        float(np.percentile(a, 99)),
        float(np.percentile(c, 50)),
        granted / asks,
    )
