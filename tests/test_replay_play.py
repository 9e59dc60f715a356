"""`replay play` into a second recorder: the same messages, in order, on time (real processes)."""

from __future__ import annotations

import json
import signal
from collections import Counter
from pathlib import Path

from mcap.reader import make_reader

from test_recorder_process import FLEET, QUBOTS, record_fleet

PLAYED = ("sample", "undecodable", "unknown")
# Timing tolerance. The player sleeps to within ~1 ms and loopback zenoh adds a few ms,
# but on a loaded 2-core runner any of the four processes can be descheduled for a
# while. So: the median error must stay under 30 ms (what an idle machine shows is 1-3
# ms) and the worst under 250 ms. A player that ignored timing (all at once: errors up
# to the whole span, 0.6 s at x4 and 2.4 s at x1) or the rate fails both.
MEDIAN_TOLERANCE_S = 0.03
WORST_TOLERANCE_S = 0.25


def played_messages(path: Path) -> list[tuple[str, bytes, int]]:
    out = []
    with open(path, "rb") as f:
        for _schema, channel, msg in make_reader(f).iter_messages(log_time_order=True):
            if channel.metadata.get("role") in PLAYED:
                out.append((channel.topic, bytes(msg.data), msg.log_time))
    return out


def qubot_liveliness(path: Path) -> Counter:
    with open(path, "rb") as f:
        changes = [json.loads(m.data) for _s, ch, m in make_reader(f).iter_messages()
                   if ch.metadata.get("role") == "liveliness"]
    return Counter((c["key"], c["kind"]) for c in changes if "/qubot/" in c["key"])


def test_play_back_at_rate_1_and_4(procs, router, tmp_path: Path) -> None:
    original = tmp_path / "original.mcap"
    record_fleet(procs, router, original)
    want = played_messages(original)
    assert len(want) > QUBOTS * 30

    # Both plays at once, each as its own fleet (--fleet) into its own recorder.
    rates = {"x1": 1.0, "x4": 4.0}
    recs = {name: procs.start("record", "--fleet", name, "--out", str(tmp_path / f"{name}.mcap"),
                              *router.mesh_args, name=f"record-{name}") for name in rates}
    for rec in recs.values():
        rec.wait_for("recorder ready")
    plays = {name: procs.start("replay", "play", str(original), "--rate", str(rate), "--fleet", name,
                               *router.mesh_args, name=f"play-{name}") for name, rate in rates.items()}
    results = {}
    for name, play in plays.items():
        results[name] = json.loads(play.wait_for("play finished", timeout=30).split("play finished ", 1)[1])
        assert play.proc.wait(10) == 0
    for rec in recs.values():
        rec.signal(signal.SIGINT)
    for rec in recs.values():
        rec.wait_for("recorder finished", timeout=15)
        assert rec.proc.wait(10) == 0

    for name, rate in rates.items():
        copy = tmp_path / f"{name}.mcap"
        got = played_messages(copy)
        assert results[name]["messages"] == len(want)
        # the same messages (bytes, undecodable ones too) on the same keys, in the same order
        renamed = [(t.replace(f"qf/{FLEET}/", f"qf/{name}/", 1), d) for t, d, _ in want]
        assert [(t, d) for t, d, _ in got] == renamed
        t0_want, t0_got = want[0][2], got[0][2]
        errors = sorted(abs((g - t0_got) / 1e9 - (w - t0_want) / 1e9 / rate)
                        for (_, _, w), (_, _, g) in zip(want, got))
        median, worst = errors[len(errors) // 2], errors[-1]
        assert median < MEDIAN_TOLERANCE_S and worst < WORST_TOLERANCE_S, f"x{rate}: {median=:.3f} s {worst=:.3f} s"
        span_want = (want[-1][2] - t0_want) / 1e9
        span_got = (got[-1][2] - t0_got) / 1e9
        assert abs(span_got - span_want / rate) < WORST_TOLERANCE_S, (rate, span_want, span_got)
        assert span_want > 4 * WORST_TOLERANCE_S  # so x1 and x4 cannot be mistaken for each other
        live = Counter({(k.replace(f"qf/{FLEET}/", f"qf/{name}/", 1), kind): n
                        for (k, kind), n in qubot_liveliness(original).items()})
        assert qubot_liveliness(copy) == live
