"""What `qubot-fleet status` knows about a fleet, from what anyone on the mesh can see.

The qubots' liveliness tokens and QubotState samples, and the mainframe's 1 Hz
MainframeState, kept current by three subscriptions; `report()` turns a snapshot into
the lines and table rows the command prints (through `cli.ui`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

from qubot_fleet.cli.client import ago, short

QNET_STATE_WAIT_S = 1.5  # qnet publishes its state every second
COLUMNS = ["QUBOT", "STATUS", "CELL", "TASK", "WORLD", "LAST SEEN"]


class FleetView:
    """Everything status shows, kept current from three subscriptions."""

    def __init__(self, client: Any) -> None:
        from qubot_fleet.contract.messages import MainframeState, QubotState
        from qubot_fleet.contract.qnet import QnetState

        self.client = client
        self.mainframe: MainframeState | None = None
        self.qnet: QnetState | None = None
        self._qnet = client.subscribe(client.keys.qnet_state, QnetState)
        self.qubots: dict[str, QubotState] = {}
        self._states = client.subscribe(client.keys.all_states, QubotState)
        self._mainframe = client.subscribe(client.keys.mainframe_state, MainframeState)

    def alive(self) -> set[str]:
        from qubot_fleet.contract.keys import BadKey, parse_key

        found: set[str] = set()
        for reply in self.client.session.liveliness().get(self.client.keys.all_qubot_tokens, timeout=1.0):
            if reply.ok is not None:
                try:
                    qubot = parse_key(str(reply.ok.key_expr)).qubot
                except BadKey:
                    continue
                if qubot:
                    found.add(qubot)
        return found

    def _qnet_alive(self) -> bool:
        replies = self.client.session.liveliness().get(self.client.keys.qnet_token, timeout=1.0)
        return any(r.ok is not None for r in replies)

    def pump(self, seconds: float, early: bool = True) -> None:
        """Take in samples for `seconds`; with `early`, stop as soon as the picture is whole
        (a MainframeState, and a state from every qubot it names)."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            got = False
            st = self._states.next(0.02)
            if st is not None:
                got = True
                self.qubots[st.id] = st
            mf = self._mainframe.next(0)
            if mf is not None:
                got = True
                self.mainframe = mf
            qn = self._qnet.next(0)
            if qn is not None:
                got = True
                self.qnet = qn
            if early and not got and self._complete():
                return

    def _complete(self) -> bool:
        return self.mainframe is not None and set(self.mainframe.qubots) <= set(self.qubots)

    def close(self) -> None:
        self._states.__exit__()
        self._mainframe.__exit__()
        self._qnet.__exit__()

    def snapshot(self) -> dict[str, Any]:
        alive = self.alive()
        qnet_alive = self._qnet_alive()
        if qnet_alive and self.qnet is None:
            # qnet publishes its state once a second: a picture completed early may not have it yet
            self.qnet = self._qnet.next(QNET_STATE_WAIT_S)
        qubots = []
        for qid in sorted(set(self.qubots) | alive):
            st = self.qubots.get(qid)
            row: dict[str, Any] = st.model_dump(mode="json") if st else {"id": qid}
            row["alive"] = qid in alive
            qubots.append(row)
        return {
            "stamp_ns": time.time_ns(),
            "fleet": self.client.keys.fleet,
            "mainframe": self.mainframe.model_dump(mode="json") if self.mainframe else None,
            "qnet": self.qnet.model_dump(mode="json") if self.qnet else None,
            "qnet_alive": qnet_alive,
            "qubots": qubots,
        }


@dataclass(frozen=True)
class Report:
    """A snapshot in words: a headline, a row per qubot (under COLUMNS), the mainframe."""

    head: str
    rows: list[list[str]]
    tail: list[str] = field(default_factory=list)


def report(snap: dict[str, Any]) -> Report:
    now = snap["stamp_ns"]
    rows = []
    for q in snap["qubots"]:
        status = q.get("status", "?") if q["alive"] else "offline"
        cell = ",".join(str(c) for c in q["cell"]) if q.get("cell") else "-"
        rows.append(
            [q["id"], status, cell, q.get("task_id") or "-", q.get("world") or "-", ago(q.get("stamp_ns"), now)]
        )
    head = f"fleet {snap['fleet']}: {len([q for q in snap['qubots'] if q['alive']])} qubot(s) alive"
    mf = snap["mainframe"]
    qnet = qnet_line(snap.get("qnet"), bool(snap.get("qnet_alive")))
    if mf is None:
        return Report(head, rows, ["mainframe: not heard from", qnet])
    counts = " ".join(f"{k} {v}" for k, v in mf["tasks"].items())
    rejected = mf.get("rejected") or {}
    return Report(
        head,
        rows,
        [
            f"mainframe: tasks {counts}; qubots seen {len(mf['qubots'])}; "
            f"heartbeat {mf['seq']} ({ago(mf['stamp_ns'], now)})",
            "rejected:  " + (" ".join(f"{k} {v}" for k, v in sorted(rejected.items())) or "none"),
            "recorder:  " + (recorder_line(mf["recorder"]) if mf.get("recorder") else "not recording"),
            "recording: " + (mf.get("recording") or "none"),
            qnet,
            *_trouble(mf, now),
        ],
    )


def qnet_line(qnet: dict[str, Any] | None, alive: bool) -> str:
    """qnet in words: alive or not, its noise and its eavesdropper."""
    if qnet is None:
        return "qnet:      " + ("alive (no state heard yet)" if alive else "not running (no quantum channel)")
    eve = qnet.get("eavesdrop")
    return (
        f"qnet:      {'alive' if alive else 'not answering'}; loss {qnet.get('loss', 0):g}, "
        f"depolarize {qnet.get('depolarize', 0):g}, eavesdropper " + (f"on {eve[0]} -> {eve[1]}" if eve else "none")
    )


def _trouble(mf: dict[str, Any], now: int) -> list[str]:
    """Lines shown only when something is wrong: benched qubots, a ledger that cannot commit."""
    lines = []
    benched = mf.get("benched") or {}
    if benched:
        lines.append(
            "benched:   "
            + ", ".join(f"{q} for {max(0, int(until) - now) / 1e9:.0f} s more" for q, until in sorted(benched.items()))
            + " (missed progress deadlines or bid requests)"
        )
    ledger = mf.get("ledger") or {}
    if ledger.get("blocked"):
        lines.append(f"ledger:    cannot commit ({ledger['blocked']}); {ledger.get('unsaved', 0)} record(s) held")
    return lines


def recorder_line(stats: dict[str, Any]) -> str:
    """The recorder's counters in words; unknown shapes fall back to the raw JSON."""
    try:
        text = (
            f"{int(stats['messages']):,} messages, {int(stats['bytes']) / 2**20:.1f} MiB, "
            f"{int(stats['channels'])} channels, {int(stats.get('undecodable', 0))} undecodable, "
            f"{int(stats.get('errors', 0))} errors -> current file {stats.get('path') or '(none: live view only)'}"
        )
        if stats.get("lost"):
            text += f"; LOST DATA ({stats.get('write_error') or 'a write failed'})"
        files = int(stats.get("files", 1))
        return text + (f" (file {files})" if files > 1 else "")
    except (KeyError, TypeError, ValueError):
        return short(stats, 200)
