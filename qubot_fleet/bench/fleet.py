"""Fleet scale: N real qubot processes at R Hz, recorded by a real `qubot-fleet record`.

Why the standalone recorder and not the mainframe's: its CPU is then the recorder's
alone. The processes come from the launcher (`Fleet`, `plan_processes`), so the bench
runs the qubots exactly as `qubot-fleet launch` does. After the run the qubots stop
first (each logs how many states it published: "after N ticks"), then the recorder
finishes its file, and the file is read back: per qubot, published vs recorded, and the
publish-to-record latency (MCAP log_time, stamped on arrival, minus the state's own
`stamp_ns`).
"""

from __future__ import annotations

import re
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from qubot_fleet.bench.fleet_runner import bench_fleet, bench_plan, start_fleet
from qubot_fleet.bench.measure import CpuMeter, percentile, pss_bytes, rss_bytes, uss_bytes
from qubot_fleet.ops.launcher import Start
from qubot_fleet.ops.process import ProcessSpec
from qubot_fleet.ops.supervisor import free_port
from qubot_fleet.progress import Progress, status_line

_TICKS = re.compile(rb"qubot (\S+) stopped .* after (\d+) ticks")


@dataclass
class QubotFigures:
    qubot: str
    published: int | None  # from the qubot's own log line; None if it did not say
    recorded: int  # distinct seqs in the recording
    first_seq: int | None
    gaps: int  # seqs missing between the first and the last recorded one (loss while running)
    rate_hz: float  # recorded states per second of its own clock
    rss_max: int
    uss: int = 0  # private (unshared) bytes at the end of the window: what the process alone costs
    pss: int = 0  # its share of every page it maps, at the end of the window
    rss: int = 0  # resident bytes at the end of the window (shared pages counted in full)
    last_seq: int | None = None
    window_missing: int = 0  # seqs missing among its states stamped inside the measured window
    window_hz: float = float("nan")  # its states recorded from the window, per second of it

    @property
    def lost(self) -> int | None:
        return None if self.published is None else max(0, self.published - self.recorded)

    @property
    def from_first_missing(self) -> int:
        """States missing from its very first one (seq 0, start-up included) to its last recorded."""
        return 0 if self.last_seq is None else self.last_seq + 1 - self.recorded


@dataclass
class FleetRun:
    qubots: int
    rate: float
    seconds: float
    start_seconds: float  # the first qubot started to every qubot ready
    start: Start = "spawn"  # how the qubots started
    figures: list[QubotFigures] = field(default_factory=list)
    latencies_ms: list[float] = field(default_factory=list)
    window_ns: tuple[int, int] = (0, 0)  # wall clock of the measured window (every qubot ready)
    window_latencies_ms: list[float] = field(default_factory=list)
    recorder_cpu: float = 0.0  # cores, during the steady window
    qubots_cpu: float = 0.0  # cores, all qubot processes together
    router_cpu: float = 0.0
    recorder_rss: int = 0
    live_cpu: float = float("nan")  # recorder cores in a second window, one Foxglove client subscribed to all
    live_rate: float = float("nan")  # messages/s that client received
    live_error: str = ""

    @property
    def published(self) -> int:
        return sum(f.published or 0 for f in self.figures)

    @property
    def recorded(self) -> int:
        return sum(f.recorded for f in self.figures)

    @property
    def lost(self) -> int:
        return sum(f.lost or 0 for f in self.figures)

    @property
    def gaps(self) -> int:
        return sum(f.gaps for f in self.figures)

    @property
    def window_missing(self) -> int:
        return sum(f.window_missing for f in self.figures)

    @property
    def from_first_missing(self) -> int:
        return sum(f.from_first_missing for f in self.figures)

    @property
    def unknown(self) -> int:
        return sum(1 for f in self.figures if f.published is None)


def read_states(path: Path, fleet: str) -> dict[str, list[tuple[int, int, int]]]:
    """(seq, stamp_ns, log_ns) per qubot id, from the `qf/<fleet>/qubot/<id>/state` channels: the
    qubot's own seq and stamp are in the message (the SDK's writer numbers and times records itself)."""
    from qubot_fleet.contract.keys import BadKey, parse_key
    from qubot_fleet.recording.reader import Recording

    def owner(topic: str) -> str | None:
        try:
            key = parse_key(topic)
        except BadKey:
            return None
        return key.qubot if key.kind == "qubot_state" and key.fleet == fleet else None

    out: dict[str, list[tuple[int, int, int]]] = {}
    with Recording(str(path)) as rec:
        for item in rec.messages(lambda ch: owner(ch.topic) is not None, ordered=False):
            qid, state = owner(item.channel.topic), item.decoded()
            try:
                row = (int(state["seq"]), int(state["stamp_ns"]), item.log_time)
            except (KeyError, TypeError, ValueError):
                continue  # not a state (undecodable ones have a channel of their own anyway)
            if qid is not None:
                out.setdefault(qid, []).append(row)
    return out


def run_fleet(
    n: int,
    rate: float,
    seconds: float,
    run_dir: Path,
    world_name: str = "rooms_with_corridor",
    seed: int = 0,
    ready_timeout: float = 300.0,
    progress: Progress | None = None,
    qubot_mode: str | None = None,
    qubot_nice: int = 5,
    start: Start = "zygote",
) -> FleetRun:
    """One fleet of `n` qubots started by `start`; `qubot_nice` lets the router and the
    recorder have the CPU first when it is short."""
    from qubot_fleet.world.grid import load_world

    say = status_line(progress)
    plan = bench_plan("bench", n, run_dir, world_name, qubot_mode, rate=rate, seed=seed, db=None, record=None)
    plan.qubot_nice, plan.start = qubot_nice, start
    fleet_name, endpoint = plan.fleet, plan.endpoint
    record = run_dir / f"fleet{n}-{start}.mcap"
    live_port = free_port()
    recorder = ProcessSpec(
        "recorder",
        [
            "record",
            "--fleet",
            fleet_name,
            "--out",
            str(record),
            "-e",
            endpoint,
            "--foxglove",
            f"127.0.0.1:{live_port}",
        ],
        ready="recorder ready",
        critical=True,
    )
    result = FleetRun(qubots=n, rate=rate, seconds=seconds, start_seconds=0.0, start=start)
    world = load_world(world_name)
    keep = lambda s: s.name != "mainframe"  # noqa: E731  (the recorder records, alone on its CPU)
    with bench_fleet(plan, world, run_dir / f"logs{n}-{start}", extra=[recorder], keep=keep) as fl:
        names = [c.name for c in fl.children if c.spec.fork]
        rss: dict[str, int] = {q: 0 for q in names}
        # spawned interpreters come WAVE at a time (all at once would starve the router);
        # forked qubots have nothing left to import and all start at once
        wave = WAVE if fl.zygote is None else None
        result.start_seconds = start_fleet(fl, ready_timeout, say, before=("recorder",), wave=wave)
        say(f"{n} qubots: all ready after {result.start_seconds:.1f} s; measuring {seconds:g} s")
        pids = {q: fl.child(q).pid for q in names}
        rec_meter = CpuMeter(fl.child("recorder").pid or 0)
        router_meter = CpuMeter(fl.child("router").pid or 0)
        q_meters = [CpuMeter(pid or 0) for pid in pids.values()]
        for meter in (rec_meter, router_meter, *q_meters):
            meter.start()
        window_start = time.time_ns()
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            for q, pid in pids.items():
                rss[q] = max(rss[q], rss_bytes(pid or 0))
            result.recorder_rss = max(result.recorder_rss, rss_bytes(fl.child("recorder").pid or 0))
            say(
                f"{n} qubots: {end - time.monotonic():4.0f} s left, recorder "
                f"{result.recorder_rss / 2**20:.0f} MB, qubot RSS max {max(rss.values()) / 2**20:.0f} MB"
            )
            time.sleep(min(1.0, max(0.0, end - time.monotonic())))
        uss = {q: uss_bytes(pid or 0) for q, pid in pids.items()}
        pss = {q: pss_bytes(pid or 0) for q, pid in pids.items()}
        rss_end = {q: rss_bytes(pid or 0) for q, pid in pids.items()}
        result.window_ns = (window_start, time.time_ns())
        result.recorder_cpu = rec_meter.stop()
        result.router_cpu = router_meter.stop()
        result.qubots_cpu = sum(m.stop() for m in q_meters)
        _live_window(result, f"ws://127.0.0.1:{live_port}", fl.child("recorder").pid or 0, seconds, say)
        say(f"{n} qubots: stopping")
        fl.stop(order=names)
        time.sleep(1.0)  # what the qubots said last is still on its way to the recorder
        fl.stop(order=["recorder", "router"])
        logs = {q: _log_bytes(fl.child(q).log_path) for q in names}
    published: dict[str, int] = {}
    for text in logs.values():
        for match in _TICKS.finditer(text):
            published[match.group(1).decode()] = int(match.group(2))
    say(f"{n} qubots: reading {record.name}")
    states = read_states(record, fleet_name)
    for q in names:
        rows = states.get(q, [])
        seqs = {s for s, _p, _l in rows}
        stamps = sorted(p for _s, p, _l in rows)
        span_s = (stamps[-1] - stamps[0]) / 1e9 if len(stamps) > 1 else 0.0
        result.figures.append(
            QubotFigures(
                qubot=q,
                published=published.get(q),
                recorded=len(seqs),
                first_seq=min(seqs) if seqs else None,
                gaps=(max(seqs) - min(seqs) + 1 - len(seqs)) if seqs else 0,
                rate_hz=(len(stamps) - 1) / span_s if span_s > 0 else float("nan"),
                rss_max=rss[q],
                uss=uss.get(q, 0),
                pss=pss.get(q, 0),
                rss=rss_end.get(q, 0),
                last_seq=max(seqs) if seqs else None,
            )
        )
        result.latencies_ms.extend((l - p) / 1e6 for _s, p, l in rows)
        lo, hi = result.window_ns
        inside = [(s, p, l) for s, p, l in rows if lo <= p <= hi]
        if inside:
            wseqs = {s for s, _p, _l in inside}
            result.figures[-1].window_missing = max(wseqs) - min(wseqs) + 1 - len(wseqs)
            result.figures[-1].window_hz = len(wseqs) / ((hi - lo) / 1e9)
        result.window_latencies_ms.extend((l - p) / 1e6 for _s, p, l in inside)
    return result


def _log_bytes(path: Path | None) -> bytes:
    return path.read_bytes() if path is not None and path.exists() else b""


def _live_window(result: FleetRun, url: str, pid: int, seconds: float, say: Callable[[str], None]) -> None:
    """A second window as long as the first, with one Foxglove client subscribed to every
    channel: the recorder's CPU then, against the window without one, is the live view's cost."""
    from qubot_fleet.bench.live_client import LiveClient

    say(f"{result.qubots} qubots: {seconds:g} s more with a Foxglove client connected")
    client = LiveClient(url)
    deadline = time.monotonic() + 10
    while client.channels == 0 and not client.error and time.monotonic() < deadline:
        time.sleep(0.05)  # the client has subscribed once it has seen the first advertise
    meter = CpuMeter(pid)
    meter.start()
    first = client.messages
    t0 = time.monotonic()
    time.sleep(seconds)
    result.live_cpu = meter.stop()
    result.live_rate = (client.messages - first) / (time.monotonic() - t0)
    client.stop()
    result.live_error = client.error or ("" if client.channels else "no channel advertised in 10 s")


def latency(run: FleetRun, q: float) -> float:
    return percentile(run.latencies_ms, q)


MB = 2**20
RSS_GOAL = 45 * MB  # per qubot process: the scale goal
USS_GOAL = 12 * MB  # private memory per qubot, forked from a zygote
START_GOAL_S = 30.0  # every qubot ready, at 256 qubots (the time scales with N: said per run)
WAVE = 16  # qubots started together (`_start_in_waves`)
FLEET_HEADERS = (
    "qubots",
    "start",
    "published",
    "recorded",
    "lost",
    "missing from seq 0",
    "of which gaps",
    "Hz per qubot",
    "min Hz",
    "p50 ms",
    "p99 ms",
    "window missing",
    "window p99 ms",
    "RSS MB mean",
    "RSS MB max",
    "USS MB mean",
    "PSS MB mean",
    "cores per qubot",
    "recorder cores",
    "+1 Foxglove client",
    "client msg/s",
    "router cores",
    "qubots cores",
    "msg/s",
    "x bare",
    "start s",
)
QUBOT_HEADERS = ("qubot", "published", "recorded", "lost", "gaps", "first seq", "Hz", "RSS MB", "PSS MB", "USS MB")
NOTE = (
    "lost = published (the qubot's own count) - recorded; gaps = missing between its first and last"
    " recorded state (loss while running, not at start or stop); Hz per qubot and window = the measured seconds after"
    " every qubot was ready (start-up excluded): seqs missing among the states stamped in it, and their"
    " publish->record p99"
)


def fleet_rows(runs: list[FleetRun], bare: float) -> list[list[object]]:
    """A row per fleet size under FLEET_HEADERS; `bare` is the yardstick's msg/s."""
    rows: list[list[object]] = []
    for r in runs:
        rss = [f.rss_max for f in r.figures]
        rates = [f.rate_hz for f in r.figures if f.rate_hz == f.rate_hz]
        window_rates = [f.window_hz for f in r.figures if f.window_hz == f.window_hz]
        offered = r.qubots * r.rate
        rows.append(
            [
                r.qubots,
                r.start,
                r.published,
                r.recorded,
                r.lost if not r.unknown else f"{r.lost} (+{r.unknown} unknown)",
                r.from_first_missing,
                r.gaps,
                sum(window_rates) / len(window_rates) if window_rates else float("nan"),
                min(rates) if rates else float("nan"),
                latency(r, 50),
                latency(r, 99),
                r.window_missing,
                percentile(r.window_latencies_ms, 99),
                sum(rss) / len(rss) / MB,
                max(rss) / MB,
                sum(f.uss for f in r.figures) / len(r.figures) / MB,
                sum(f.pss for f in r.figures) / len(r.figures) / MB,
                r.qubots_cpu / r.qubots,
                r.recorder_cpu,
                r.live_cpu,
                r.live_rate,
                r.router_cpu,
                r.qubots_cpu,
                offered,
                offered / bare if bare else float("nan"),
                r.start_seconds,
            ]
        )
    return rows


def qubot_rows(r: FleetRun) -> list[list[object]]:
    """A row per qubot of one fleet under QUBOT_HEADERS ('?': the qubot did not say)."""
    return [
        [
            f.qubot,
            f.published if f.published is not None else "?",
            f.recorded,
            f.lost if f.lost is not None else "?",
            f.gaps,
            f.first_seq,
            f.rate_hz,
            f.rss_max / MB,
            f.pss / MB,
            f.uss / MB,
        ]
        for f in r.figures
    ]


def goal_line(r: FleetRun) -> str:
    no_loss = r.lost == 0 and r.unknown == 0 and r.from_first_missing == 0
    rss_ok = max(f.rss_max for f in r.figures) < RSS_GOAL
    uss = max(f.uss for f in r.figures)
    fast = r.start_seconds < START_GOAL_S
    return (
        f"goal {r.qubots} qubots ({r.start}) at {r.rate:g} Hz: 0 lost from each first state -> "
        f"{'met' if no_loss else 'MISSED'} ({r.from_first_missing} missing from seq 0,"
        f" {r.window_missing} in the measured window); "
        f"RSS < {RSS_GOAL // MB} MB per qubot -> {'met' if rss_ok else 'MISSED'}; "
        f"USS < {USS_GOAL // MB} MB -> {'met' if uss < USS_GOAL else 'MISSED'} (max {uss / MB:.1f});"
        f" ready in < {START_GOAL_S:g} s -> {'met' if fast else 'MISSED'} ({r.start_seconds:.1f} s)"
    )
