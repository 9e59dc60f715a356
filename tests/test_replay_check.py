"""`replay check` on recordings written by the project's recorder: exit 0 on a clean run,
1 on conflicts, the truncated file read as far as it goes, 2 on a file that is no MCAP;
the independent reader (tests/mcap_intervals.py) agrees; the scene draws grants and waits."""

from __future__ import annotations

import json
import random
from collections.abc import Iterator
from pathlib import Path

from conftest import run_cli
from mcap.reader import make_reader
from mcap_intervals import canonical
from mcap_intervals import conflicts as independent

from qubot_fleet.contract import messages as m
from qubot_fleet.contract.codec import encode
from qubot_fleet.nodes.recorder import Recorder
from qubot_fleet.recording.traffic_scene import qubot_colour

S = 1_000_000_000
MS = 1_000_000
T0 = 1_800_000_000 * S
FLEET = "default"

Cell = tuple[int, int]


def track(
    qubot: str,
    moves: list[tuple[float, Cell]],
    until: float,
    *,
    waits: tuple[tuple[float, float, str, Cell], ...] = (),
    period: float = 0.5,
    exact: bool = True,
) -> Iterator[tuple[float, m.QubotState]]:
    """A qubot's states: one the moment it enters each cell, one per `period` between,
    up to `until`; its grants are the next two cells of its moves, its waits the spans
    given (start, end, holder, cell)."""
    ticks = {round(k * period, 6) for k in range(int(until / period) + 1)}
    times = sorted(ticks | {t for t, _ in moves if t <= until})
    seq = 0
    for t in times:
        done = [(at, c) for at, c in moves if at <= t]
        if not done:
            continue
        moved, cell = done[-1]
        ahead = [list(c) for at, c in moves if at > t][:2]
        waiting = next(((h, c, s) for s, e, h, c in waits if s <= t < e), None)
        view = m.TrafficView(
            report=seq,
            granted=ahead,
            waiting_for=waiting[0] if waiting else None,
            wait_cell=list(waiting[1]) if waiting else None,
            waited_ms=int((t - waiting[2]) * 1000) if waiting else 0,
        )
        yield (
            t,
            m.QubotState(
                id=qubot,
                seq=seq,
                stamp_ns=T0 + int(t * S),
                cell=list(cell),
                status="busy" if ahead else "idle",
                moved_ns=T0 + int(moved * S) if exact else None,
                boot_ns=T0 - 5 * S if exact else None,
                traffic=view if exact else None,
            ),
        )
        seq += 1


def record(path: Path, tracks: list[list[tuple[float, m.QubotState]]], gone: dict[str, float] | None = None) -> Path:
    rec = Recorder(str(path), FLEET, {}, chunk_size=4096)
    events = sorted((t, s.id, s) for tr in tracks for t, s in tr)
    for q in sorted({s.id for _t, _q, s in events}):
        rec.record_liveliness(f"qf/{FLEET}/qubot/{q}", "put", T0)
    last = None
    for t, q, state in events:
        if last is not None and t != last:
            rec._tick()  # the recorder's timer step: scenes are drawn from each tick's latest states
        last = t
        rec.record_sample(f"qf/{FLEET}/qubot/{q}/state", encode(state), T0 + int(t * S) + MS)
    for q, t in (gone or {}).items():
        rec.record_liveliness(f"qf/{FLEET}/qubot/{q}", "delete", T0 + int(t * S))
    rec.record_liveliness(f"qf/{FLEET}/qubot/zz", "put", T0 + 12 * S)  # the recording runs to 12 s
    rec.close()
    return path


def corridor(until: float = 10.0) -> list[list[tuple[float, m.QubotState]]]:
    """q01 leads along row 0, q02 follows a cell behind and waits for it; q03 stands idle
    at (2, 2) and is killed at 3 s (silent after that: its cell stays held)."""
    lead = [(0.0, (0, 2)), (1.0, (0, 3)), (2.0, (0, 4)), (4.0, (0, 5))]
    follow = [(0.0, (0, 1)), (1.2, (0, 2)), (2.3, (0, 3)), (4.1, (0, 4))]
    return [
        list(track("q01", lead, until)),
        list(track("q02", follow, until, waits=((2.3, 4.1, "q01", (0, 4)),))),
        list(track("q03", [(0.0, (2, 2))], 3.0)),
    ]


def crowded(until: float = 10.0) -> list[list[tuple[float, m.QubotState]]]:
    """The corridor, plus q04 driving onto the dead q03's cell at 6 s (a vertex conflict)
    and q05 and q06 swapping (4, 0) and (4, 1) at one instant."""
    return corridor(until) + [
        list(track("q04", [(0.0, (2, 0)), (5.0, (2, 1)), (6.0, (2, 2)), (7.0, (2, 3))], until)),
        list(track("q05", [(0.0, (4, 0)), (4.0, (4, 1))], until)),
        list(track("q06", [(0.0, (4, 1)), (4.0, (4, 0))], until)),
    ]


def mine(path: Path) -> tuple[int, dict]:
    run = run_cli("replay", "check", str(path), "--json")
    return run.returncode, json.loads(run.stdout)


def agree(path: Path) -> dict:
    """`replay check --json` and the independent reading report the same conflicts."""
    _rc, report = mine(path)
    other = independent(str(path))
    ours = sorted(
        (
            (c["kind"], tuple(c["cell"]), frozenset((c["first"], c["second"])), c["start_ns"])
            for c in report["vertex_conflicts"]
        ),
        key=canonical,
    )
    theirs = [(k, tuple(c), pair, t) for k, c, pair, t in other["vertex"]]
    assert ours == theirs
    ours_swaps = sorted(
        (
            (
                frozenset((s["a"], s["b"])),
                frozenset((tuple(s["a_cell"]), tuple(s["b_cell"]))),
                min(s["a_ns"], s["b_ns"]),
            )
            for s in report["swaps"]
        ),
        key=canonical,
    )
    assert ours_swaps == other["swaps"]
    assert report["states"] + report["duplicates"] == other["states"]  # every state read, each counted once
    return report


def test_a_clean_corridor_exits_0_with_its_waits_and_the_dead_qubots_cell_held(tmp_path: Path) -> None:
    path = record(tmp_path / "clean.mcap", corridor(), gone={"q03": 3.5})
    run = run_cli("replay", "check", str(path))
    assert run.returncode == 0, run.stdout + run.stderr
    assert "0 vertex conflict(s), 0 swap(s)" in run.stdout and "intervals exact" in run.stdout
    rc, report = mine(path)
    assert rc == 0 and report["ok"] and report["complete"]
    q = {row["qubot"]: row for row in report["qubots"]}
    assert q["q01"]["moves"] == 3 and q["q02"]["moves"] == 3 and q["q03"]["moves"] == 0
    # last states at 3 s (q03, killed) and 10 s (the others); the file ends at 12 s
    assert q["q03"]["silent_ns"] == 9 * S and q["q01"]["silent_ns"] == 2 * S
    held = next(iv for iv in report["intervals"] if iv["qubot"] == "q03")
    assert held["open"] and held["leave_ns"] >= T0 + 12 * S  # silent from 3 s, held to the file's end
    assert report["waits"]["count"] == 1 and report["waits"]["pairs"][0]["waiting_for"] == "q01"
    assert abs(report["waits"]["max_s"] - 1.8) < 0.01  # 2.3 s to 4.1 s, when it entered (0, 4)
    (episode,) = report["waits"]["episodes"]
    assert (episode["qubot"], episode["waiting_for"], episode["cell"]) == ("q02", "q01", [0, 4])
    assert episode["end_ns"] == T0 + int(4.1 * S) and not episode["open"]
    assert agree(path)["ok"]


def test_conflicts_exit_1_and_both_readers_find_the_same_ones(tmp_path: Path) -> None:
    path = record(tmp_path / "crowded.mcap", crowded(), gone={"q03": 3.5})
    run = run_cli("replay", "check", str(path))
    assert run.returncode == 1 and "vertex conflicts" in run.stdout and "swaps" in run.stdout
    report = agree(path)
    kinds = {(c["kind"], tuple(c["cell"]), c["first"], c["second"]) for c in report["vertex_conflicts"]}
    assert ("overlap", (2, 2), "q03", "q04") in kinds  # onto the dead qubot's cell
    assert {frozenset((s["a"], s["b"])) for s in report["swaps"]} == {frozenset(("q05", "q06"))}


def test_a_cut_file_is_checked_as_far_as_it_goes_and_says_so(tmp_path: Path) -> None:
    path = record(tmp_path / "crowded.mcap", crowded(), gone={"q03": 3.5})
    data = path.read_bytes()
    with open(path, "rb") as f:
        chunks = sorted(make_reader(f).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset)
    victim = chunks[len(chunks) * 3 // 4]
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: victim.chunk_start_offset + victim.chunk_length // 2])
    rc, report = mine(cut)
    assert not report["complete"] and report["file_state"] == "truncated" and report["lost"]
    assert 0 < report["states"] < mine(path)[1]["states"]
    assert rc == (1 if report["vertex_conflicts"] or report["swaps"] else 0)
    assert "cut at byte" in run_cli("replay", "check", str(cut)).stdout
    agree(cut)
    unfinished = tmp_path / "unfinished.mcap"  # what a killed recorder leaves: whole chunks, no summary
    unfinished.write_bytes(data[: victim.chunk_start_offset])
    rc, report = mine(unfinished)
    assert report["file_state"] == "eof" and not report["complete"] and not report["lost"]
    assert rc == (1 if report["vertex_conflicts"] or report["swaps"] else 0)
    agree(unfinished)


def test_a_file_that_is_no_recording_is_one_line_and_exit_2(tmp_path: Path) -> None:
    bad = tmp_path / "notes.mcap"
    bad.write_text("not a recording\n")
    for target in (bad, tmp_path / "missing.mcap"):
        run = run_cli("replay", "check", str(target))
        assert run.returncode == 2 and run.stdout == "" and run.stderr.count("\n") == 1, run.stderr


def test_v3_states_without_moved_ns_are_checked_approximately(tmp_path: Path) -> None:
    tracks = [
        list(track("q01", [(0.0, (0, 0)), (2.0, (0, 1))], 5.0, exact=False)),
        list(track("q02", [(0.0, (1, 1)), (3.0, (0, 1))], 5.0, exact=False)),
    ]
    path = record(tmp_path / "v3.mcap", tracks)
    run = run_cli("replay", "check", str(path))
    assert run.returncode == 1 and "intervals approximate" in run.stdout
    assert agree(path)["approximate"]


def test_the_scene_draws_grants_in_the_qubots_colour_and_wait_arrows(tmp_path: Path) -> None:
    path = record(tmp_path / "scene.mcap", corridor())
    with open(path, "rb") as f:
        updates = [
            json.loads(bytes(msg.data)) for _s, _c, msg in make_reader(f).iter_messages(topics=["/foxglove/scene"])
        ]
    grants = [e for u in updates for e in u["entities"] if e["id"] == "granted/q02"]
    assert grants, "no grant squares drawn"
    first = grants[0]["cubes"]
    assert [(c["pose"]["position"]["x"], c["pose"]["position"]["y"]) for c in first] == [(2.0, 0.0), (3.0, 0.0)]
    r, g, b, a = qubot_colour("q02", 0.35)
    assert first[0]["color"] == {"r": r, "g": g, "b": b, "a": a} and a < 1
    arrows = [e for u in updates for e in u["entities"] if e["id"] == "wait/q02"]
    assert arrows and arrows[0]["arrows"] and {"key": "waiting_for", "value": "q01"} in arrows[0]["metadata"]
    pos = arrows[0]["arrows"][0]["pose"]["position"]
    assert (pos["x"], pos["y"]) == (3.0, 0.0)  # from the waiter at (0, 3), towards q01 at (0, 4)
    assert arrows[0]["arrows"][0]["pose"]["orientation"]["w"] == 1.0  # pointing +x: along the row
    deleted = {d["id"] for u in updates for d in u["deletions"]}
    assert "wait/q02" in deleted and "granted/q02" in deleted  # the wait ended, the grants ran out


def random_fleet(seed: int, qubots: int = 8, side: int = 4, seconds: float = 20.0) -> list[tuple[int, m.QubotState]]:
    """Random walks on a small open grid (so conflicts and swaps happen), states on each
    move and at 2 Hz, some delivered twice or late; one qubot restarts halfway."""
    rng = random.Random(seed)
    out: list[tuple[int, m.QubotState]] = []
    for k in range(qubots):
        q = f"q{k + 1:02d}"
        cell = (rng.randrange(side), rng.randrange(side))
        boot, seq, moved, t = T0 - S, 0, T0, 0.0
        while t < seconds:
            t += rng.choice((0.5, rng.uniform(0.05, 0.5)))
            if rng.random() < 0.5:
                r, c = cell
                cell = rng.choice(
                    [
                        (r + dr, c + dc)
                        for dr, dc in ((0, 1), (1, 0), (0, -1), (-1, 0))
                        if 0 <= r + dr < side and 0 <= c + dc < side
                    ]
                )
                moved = T0 + int(t * S)
            if k == 0 and seconds / 2 <= t < seconds / 2 + 0.6 and boot == T0 - S:
                boot, seq = T0 + int(t * S), 0  # a new process, counting from 0 again
            state = m.QubotState(
                id=q, seq=seq, stamp_ns=T0 + int(t * S), cell=list(cell), status="busy", moved_ns=moved, boot_ns=boot
            )
            seq += 1
            log = T0 + int(t * S) + MS + (rng.randrange(300) * MS if rng.random() < 0.1 else 0)  # some late
            out.append((log, state))
            if rng.random() < 0.05:
                out.append((log + 50 * MS, state))  # and some twice
    return out


def test_random_fleets_read_the_same_by_both_readers(tmp_path: Path) -> None:
    found = 0
    for seed in range(3):
        path = tmp_path / f"random-{seed}.mcap"
        rec = Recorder(str(path), FLEET, {}, chunk_size=4096)
        for log, state in sorted(random_fleet(seed), key=lambda x: x[0]):
            rec.record_sample(f"qf/{FLEET}/qubot/{state.id}/state", encode(state), log)
        rec.close()
        report = agree(path)
        assert report["duplicates"] > 0
        found += len(report["vertex_conflicts"]) + len(report["swaps"])
    assert found > 0  # the instances do exercise the conflict paths
