"""Recorder throughput: the highest rate each sink takes without loss, ramped until it loses.

Sinks are real processes on a real router (`bench.sink`): a bare zenoh subscriber that
counts (the yardstick) and the recorder as `qubot-fleet record` runs it. The load is a
`bench.publisher` process sending QubotState JSON for K stand-in qubots. A step at rate
R passes when, `grace` seconds after the publisher finished, the sink has *written*
everything sent (so a recorder that queues faster than it writes fails too: that rate
is not sustained). After the first loss the ramp bisects between the last good and the
first bad rate until they are within `resolution` (5%) of each other, so the figure is
known to that resolution. The bare writers (the Foxglove SDK's, which the recorder uses,
and the `mcap` library's) run in this process on the same payloads, no mesh.
"""

from __future__ import annotations

import os
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from qubot_fleet.contract.keys import Keys
from qubot_fleet.ops.lab import local_router
from qubot_fleet.ops.process import Ladder, ProcessSpec
from qubot_fleet.ops.supervisor import Supervisor
from qubot_fleet.progress import Progress, status_line

PUBLISHER = "qubot_fleet.bench.publisher"
SINK = "qubot_fleet.bench.sink"


@dataclass
class Step:
    target: float
    sent: int
    achieved: float  # what the publisher reached, messages/s
    written: int
    sink_cpu_us: float  # sink CPU (all its threads) per message sent, microseconds

    @property
    def lost(self) -> int:
        return max(0, self.sent - self.written)


@dataclass
class Ramp:
    mode: str
    steps: list[Step] = field(default_factory=list)

    def best(self) -> Step | None:
        ok = [s for s in self.steps if s.lost == 0]
        return max(ok, key=lambda s: s.achieved) if ok else None

    @property
    def max_rate(self) -> float:
        b = self.best()
        return b.achieved if b else 0.0

    @property
    def publisher_limited(self) -> bool:
        """True when no step lost anything: the load generator, not the sink, ran out."""
        return all(s.lost == 0 for s in self.steps)


class _Sink:
    def __init__(self, procs: Supervisor, mode: str, fleet: str, endpoint: str, out: Path) -> None:
        self.procs = procs
        args = ["--mode", mode, "--fleet", fleet, "-e", endpoint, "--out", str(out), "--every", "0.1"]
        self.proc = procs.spawn(ProcessSpec(f"sink-{mode}", args, module=SINK, ready="sink ready"), ready_timeout=30)

    def counts(self) -> dict:
        return self.proc.last_json("sink-report ") or {"written": 0, "received": 0, "cpu": 0.0, "t": time.monotonic()}

    def stop(self) -> None:
        """Stopped and forgotten; 20 s for the recorder to finish its file."""
        if self.proc in self.procs.children:
            self.procs.remove(self.proc, Ladder.of(20.0))


def run_step(
    procs: Supervisor, sink: _Sink, fleet: str, endpoint: str, rate: float, seconds: float, qubots: int, grace: float
) -> Step:
    before = sink.counts()
    args = [
        "--fleet",
        fleet,
        "-e",
        endpoint,
        "--qubots",
        str(qubots),
        "--rate",
        f"{rate:g}",
        "--seconds",
        f"{seconds:g}",
    ]
    pub = procs.spawn(ProcessSpec("publisher", args, module=PUBLISHER))
    try:
        done = pub.wait_json("publisher done ", timeout=seconds + 40)
    finally:
        procs.remove(pub)
    if "error" in done:
        raise RuntimeError(f"publisher: {done['error']}")
    deadline = time.monotonic() + grace
    after = sink.counts()
    while time.monotonic() < deadline:  # done early when everything is written
        time.sleep(0.05)
        after = sink.counts()
        if after["written"] - before["written"] >= done["sent"]:
            break
    sent = int(done["sent"])
    return Step(
        target=rate,
        sent=sent,
        achieved=float(done["rate"]),
        written=int(after["written"] - before["written"]),
        sink_cpu_us=(after["cpu"] - before["cpu"]) / max(sent, 1) * 1e6,
    )


def ramp(
    procs: Supervisor,
    mode: str,
    endpoint: str,
    start: float,
    factor: float,
    max_rate: float,
    seconds: float,
    qubots: int,
    grace: float,
    refine: int,
    workdir: Path,
    on_step: Callable[[str, Step], None] | None = None,
    resolution: float = 0.05,
) -> Ramp:
    """Rates start, start*factor, ... until a step loses (or the publisher cannot keep up),
    then bisection between the last good and the first bad rate until they are within
    `resolution` of each other (at most `refine` steps)."""
    result = Ramp(mode)
    fleet = f"bench{os.getpid()}{mode}"
    n_files = [0]

    def new_sink() -> _Sink:
        n_files[0] += 1
        return _Sink(procs, mode, fleet, endpoint, workdir / f"{mode}_{n_files[0]}.mcap")

    sink = new_sink()
    good, bad = None, None
    rate = start
    try:
        while rate <= max_rate:
            step = run_step(procs, sink, fleet, endpoint, rate, seconds, qubots, grace)
            result.steps.append(step)
            if on_step:
                on_step(mode, step)
            if step.lost:
                bad = rate
                break
            good = rate
            if step.achieved < 0.9 * rate:  # the publisher is the limit now; more asks nothing new
                break
            rate *= factor
        for _ in range(refine if (good and bad) else 0):
            if good and bad and (bad - good) / good <= resolution:
                break
            sink.stop()
            sink = new_sink()  # a fresh sink: no backlog from the failed step
            mid = (good + bad) / 2  # type: ignore[operator]
            step = run_step(procs, sink, fleet, endpoint, mid, seconds, qubots, grace)
            result.steps.append(step)
            if on_step:
                on_step(mode, step)
            if step.lost:
                bad = mid
            else:
                good = mid
    finally:
        sink.stop()
    return result


def mcap_writer_rate(messages: int, qubots: int = 8) -> float:
    """Messages/s of a bare mcap Writer (zstd chunks of 1 MiB, as the recorder) writing
    the same QubotState payloads on one channel per qubot."""
    from mcap.writer import CompressionType, Writer

    from qubot_fleet.bench.publisher import CELLS, template
    from qubot_fleet.contract.messages import now_ns

    parts = [[template(f"b{i + 1:02d}", c) for c in CELLS] for i in range(qubots)]
    with tempfile.TemporaryDirectory() as tmp, open(Path(tmp) / "bare.mcap", "wb") as fh:
        w = Writer(fh, chunk_size=1 << 20, compression=CompressionType.ZSTD)
        w.start(profile="", library="bench")
        sid = w.register_schema("qubot_fleet.QubotState", "jsonschema", b"{}")
        cids = [w.register_channel(Keys("b").qubot_state(f"b{i + 1:02d}"), "json", sid) for i in range(qubots)]
        t0 = time.perf_counter()
        for n in range(messages):
            i = n % qubots
            head, middle, tail = parts[i][(n // qubots) % len(CELLS)]
            stamp = now_ns()
            data = head + str(n // qubots).encode() + middle + str(stamp).encode() + tail
            w.add_message(cids[i], log_time=time.time_ns(), data=data, publish_time=stamp, sequence=n // qubots)
        w.finish()
        return messages / (time.perf_counter() - t0)


def sdk_writer_rate(messages: int, qubots: int = 8) -> float:
    """Messages/s of the Foxglove SDK's MCAP writer (zstd chunks of 1 MiB, as the recorder)
    fed through its channels, the same payloads, one channel per qubot."""
    import foxglove
    from foxglove.mcap import MCAPWriteOptions

    from qubot_fleet.bench.publisher import CELLS, template
    from qubot_fleet.contract.messages import now_ns

    parts = [[template(f"b{i + 1:02d}", c) for c in CELLS] for i in range(qubots)]
    ctx = foxglove.Context()
    schema = foxglove.Schema(name="qubot_fleet.QubotState", encoding="jsonschema", data=b"{}")
    chans = [
        ctx._create_channel(Keys("b").qubot_state(f"b{i + 1:02d}"), message_encoding="json", schema=schema)
        for i in range(qubots)
    ]
    with tempfile.TemporaryDirectory() as tmp:
        options = MCAPWriteOptions(profile="", chunk_size=1 << 20, compression_threads=0)
        w = foxglove.open_mcap(str(Path(tmp) / "sdk.mcap"), context=ctx, writer_options=options)
        t0 = time.perf_counter()
        for n in range(messages):
            i = n % qubots
            head, middle, tail = parts[i][(n // qubots) % len(CELLS)]
            data = head + str(n // qubots).encode() + middle + str(now_ns()).encode() + tail
            chans[i].log(data, time.time_ns())
        w.close()
        return messages / (time.perf_counter() - t0)


def recorder_call_rate(messages: int, qubots: int = 8) -> float:
    """Messages/s of `Recorder.record_sample` called in a loop: the recorder's own ceiling,
    no mesh, no threads (a diagnostic between the mcap Writer and the recorder process)."""
    from qubot_fleet.bench.publisher import CELLS, template
    from qubot_fleet.contract.messages import now_ns
    from qubot_fleet.nodes.recorder import Recorder

    keys = Keys("bench")
    parts = [(keys.qubot_state(f"b{i + 1:02d}"), [template(f"b{i + 1:02d}", c) for c in CELLS]) for i in range(qubots)]
    with tempfile.TemporaryDirectory() as tmp:
        rec = Recorder(str(Path(tmp) / "calls.mcap"), "bench", {})
        try:
            key, cells = parts[0]
            head, middle, tail = cells[0]
            # untimed: the first state loads its world for the Foxglove scene (numpy import, once)
            rec.record_sample(key, head + b"0" + middle + str(now_ns()).encode() + tail, time.time_ns())
            t0 = time.perf_counter()
            for n in range(1, messages + 1):
                key, cells = parts[n % qubots]
                head, middle, tail = cells[(n // qubots) % len(CELLS)]
                rec.record_sample(
                    key, head + str(n // qubots).encode() + middle + str(now_ns()).encode() + tail, time.time_ns()
                )
            return messages / (time.perf_counter() - t0)
        finally:
            rec.close()


def bare_receive_rate(seconds: float = 2.0, qubots: int = 8) -> tuple[float, float]:
    """(received/s, sent/s) of a bare zenoh subscriber process flooded by a publisher process
    on a router of their own: what this machine's mesh carries into one Python process."""
    with Supervisor() as procs:
        endpoint = local_router(procs)
        fleet = f"bench{os.getpid()}flood"
        with tempfile.TemporaryDirectory() as tmp:
            sink = _Sink(procs, "bare", fleet, endpoint, Path(tmp) / "unused.mcap")
            try:
                step = run_step(procs, sink, fleet, endpoint, 0.0, seconds, qubots, grace=0.5)
            finally:
                sink.stop()
    duration = step.sent / step.achieved if step.achieved > 0 else seconds
    return step.written / duration, step.achieved


@dataclass(frozen=True)
class RecorderBench:
    """Everything `qubot-fleet bench recorder` measures, in one run."""

    writer: float  # bare mcap Writer, messages/s, in-process
    sdk: float  # bare Foxglove SDK writer, messages/s, in-process
    calls: float  # Recorder.record_sample, messages/s, in-process
    bare: Ramp  # the bare zenoh subscriber process
    recorder: Ramp  # the recorder process

    def ratio(self, rate: float) -> float:
        """`rate` against what the bare subscriber sustained."""
        return rate / self.bare.max_rate if self.bare.max_rate > 0 else float("nan")


def run_recorder_bench(
    start_rate: float,
    factor: float,
    max_rate: float,
    seconds: float,
    qubots: int,
    grace: float,
    refine: int,
    writer_messages: int,
    workdir: Path,
    progress: Progress | None = None,
) -> RecorderBench:
    """The two in-process yardsticks, then both sinks ramped on one router."""
    say = status_line(progress)

    def on_step(mode: str, s: Step) -> None:
        say(
            f"{mode}: {s.target:,.0f}/s asked, {s.achieved:,.0f}/s sent, {s.sent - s.lost}/{s.sent} written"
            f"{' LOSS' if s.lost else ''}"
        )

    say("bare mcap Writer")
    writer = mcap_writer_rate(writer_messages, qubots)
    say("bare Foxglove SDK writer")
    sdk = sdk_writer_rate(writer_messages, qubots)
    say("Recorder.record_sample in-process")
    calls = recorder_call_rate(writer_messages, qubots)
    ramps = {}
    with Supervisor() as procs:
        endpoint = local_router(procs)
        for mode in ("bare", "recorder"):
            ramps[mode] = ramp(
                procs, mode, endpoint, start_rate, factor, max_rate, seconds, qubots, grace, refine, workdir, on_step
            )
    return RecorderBench(writer, sdk, calls, ramps["bare"], ramps["recorder"])


STEP_HEADERS = ("sink", "asked/s", "sent/s", "sent", "written", "lost", "sink cpu us/msg")
SUMMARY_HEADERS = ("what", "max msg/s without loss", "x bare subscriber", "x bare mcap Writer", "sink cpu us/msg")
GOAL = 0.9  # the recorder sustains at least this share of the bare subscriber's rate


def step_rows(b: RecorderBench) -> list[list[object]]:
    """Every step of both ramps under STEP_HEADERS."""
    return [
        [r.mode, s.target, s.achieved, s.sent, s.written, s.lost, s.sink_cpu_us]
        for r in (b.bare, b.recorder)
        for s in r.steps
    ]


def summary_rows(b: RecorderBench) -> list[list[object]]:
    """Each sink's best rate under SUMMARY_HEADERS, against both yardsticks."""

    def cpu(r: Ramp) -> float:
        best = r.best()
        return best.sink_cpu_us if best else float("nan")

    base, rec, nan = b.bare.max_rate, b.recorder.max_rate, float("nan")
    return [
        ["bare zenoh subscriber (process)", base, 1.0, base / b.writer, cpu(b.bare)],
        ["recorder (process, mesh)", rec, b.ratio(rec), rec / b.writer, cpu(b.recorder)],
        ["Recorder.record_sample (in-process)", b.calls, b.ratio(b.calls), b.calls / b.writer, nan],
        ["bare Foxglove SDK writer (in-process)", b.sdk, b.ratio(b.sdk), b.sdk / b.writer, nan],
        ["bare mcap Writer (in-process)", b.writer, b.ratio(b.writer), 1.0, nan],
    ]


def yardstick_line(b: RecorderBench) -> str:
    note = " (publisher-limited: a lower bound)" if b.bare.publisher_limited else ""
    return (
        f"yardstick: bare zenoh subscriber sustains {b.bare.max_rate:,.0f} msg/s{note}; "
        f"bare Foxglove SDK writer {b.sdk:,.0f} msg/s; bare mcap Writer {b.writer:,.0f} msg/s"
    )


def resolution_of(r: Ramp) -> float:
    """How well the ramp pins the sink's rate: (first bad - last good) / last good; inf if open."""
    good = [s.target for s in r.steps if s.lost == 0]
    bad = [s.target for s in r.steps if s.lost]
    if not good or not bad:
        return float("inf")
    above = [x for x in bad if x > max(good)]
    return (min(above) - max(good)) / max(good) if above else float("inf")


def goal_line(b: RecorderBench) -> str:
    share = b.ratio(b.recorder.max_rate)
    res = max(resolution_of(b.bare), resolution_of(b.recorder))
    known = f"resolution {res:.0%}" if res != float("inf") else "an open bound (no loss seen in one of the ramps)"
    verdict = "met" if share >= GOAL else "MISSED"
    return f"goal: recorder >= {GOAL:g} x bare subscriber: {share:.3g} ({known}) -> {verdict}"
