"""The dispatcher's watch on its qubots: what it knows of each, progress deadlines,
strikes and benching.

A holder silent past its deadline loses its attempt (the dispatcher's rule) and gets a
strike; strikes, or runs of bid requests left unanswered, bench a qubot from auctions
for `bench_s` (the rules are in the dispatcher's docstring).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from qubot_fleet.contract.messages import Bid, QubotState
from qubot_fleet.dispatch.actions import Action, Note
from qubot_fleet.dispatch.config import NS, DispatcherConfig


@dataclass
class QubotView:
    """What the mainframe knows of one qubot, for `status`."""

    id: str
    alive: bool = False
    last_seen_ns: int = 0
    state: QubotState | None = None
    last_state_ns: int = 0  # when its last state arrived (a token alone says less)
    strikes: int = 0  # missed progress deadlines and runs of unanswered bids since the last bench
    silent_bids: int = 0  # bid requests unanswered in a row
    benched_until_ns: int = 0  # left out of auctions until then


@dataclass(frozen=True)
class Miss:
    """A holder silent past its deadline: `what` it did not report within `limit_s`."""

    task_id: str
    attempt: int
    qubot: str
    what: str
    limit_s: float


class Watch:
    def __init__(self, config: DispatcherConfig, stats: Counter[str]) -> None:
        self.config = config
        self.stats = stats
        self.qubots: dict[str, QubotView] = {}
        self._heard: dict[str, int] = {}  # task id -> when its current holder last showed it works

    def view(self, qubot: str) -> QubotView:
        view = self.qubots.get(qubot)
        if view is None:
            view = self.qubots[qubot] = QubotView(qubot)
        return view

    def alive(self, qubot: str) -> bool:
        view = self.qubots.get(qubot)
        return view is not None and view.alive

    def ready(self, now: int) -> set[str]:
        """Alive qubots not benched now."""
        return {q for q, v in self.qubots.items() if v.alive and v.benched_until_ns <= now}

    # ---- progress deadlines -------------------------------------------------------------

    def heard(self, task_id: str, now: int) -> None:
        """The task's current holder showed it works (or was just awarded it)."""
        self._heard[task_id] = now

    def heard_again(self, task_id: str, now: int) -> None:
        """An Ack: the deadline for `started` runs from now, if the task is watched."""
        if task_id in self._heard:
            self._heard[task_id] = now

    def forget(self, task_id: str) -> None:
        self._heard.pop(task_id, None)

    def overdue(self, now: int, held: Mapping[str, tuple[str, int, str]], acked: set[str]) -> list[Miss]:
        """The holders silent past their deadline. `held`: task id -> (qubot, attempt, state)
        of the tasks a qubot holds; `acked`: those whose Assignment was acknowledged (the
        others are the Assignment's own retries' business)."""
        out: list[Miss] = []
        for task_id, heard in list(self._heard.items()):
            holding = held.get(task_id)
            if holding is None:
                self._heard.pop(task_id, None)
                continue
            if task_id not in acked:
                continue
            qubot, attempt, state = holding
            limit = self.config.underway_within_s if state == "assigned" else self.config.progress_every_s
            if now - heard > int(limit * NS):
                out.append(Miss(task_id, attempt, qubot, "started" if state == "assigned" else "progress", limit))
        return out

    # ---- strikes and benching -----------------------------------------------------------

    def count_bid_silence(self, asked: Iterable[str], bids: list[Bid], now: int) -> list[Action]:
        """A qubot asked for a bid that said nothing in the window, while another did, adds
        to its run of silences (when nobody answered, the fault is more likely this side's:
        a loaded mainframe or its link, so nobody is counted).

        A qubot whose state arrived within `state_fresh_s` is alive, so its silence is
        more likely a slow link (a remote host behind a 20 ms link and a loaded router
        answers after the window) than a mute bidder: it is benched only after
        `slow_bids_factor` times as many silences in a row. Without this, a shaped
        four-host mesh benched 24-95 of its 96 remote qubots within seconds."""
        answered = {b.qubot for b in bids}
        out: list[Action] = []
        if not answered:
            return out
        for qubot in asked:
            view = self.qubots.get(qubot)
            if view is None or not view.alive:
                continue
            if qubot in answered:
                view.silent_bids = 0
                continue
            self.stats["unanswered-bid"] += 1
            view.silent_bids += 1
            limit = self.config.silent_bids_limit
            if view.last_state_ns and now - view.last_state_ns <= self.config.state_fresh_s * 1e9:
                limit *= self.config.slow_bids_factor
            if view.silent_bids >= limit:  # in a row: a late bid is not enough
                view.silent_bids = 0
                out += self._bench(qubot, f"no bid in {limit} auctions in a row", now)
        return out

    def strike(self, qubot: str, why: str, now: int) -> list[Action]:
        view = self.view(qubot)
        view.strikes += 1
        if view.strikes < self.config.strikes_limit:
            return [Note("info", f"{qubot}: strike {view.strikes} of {self.config.strikes_limit} ({why})")]
        return self._bench(qubot, why, now)

    def _bench(self, qubot: str, why: str, now: int) -> list[Action]:
        view = self.view(qubot)
        view.strikes = 0
        view.benched_until_ns = now + int(self.config.bench_s * NS)
        self.stats["benched"] += 1
        return [Note("warning", f"{qubot} left out of auctions for {self.config.bench_s:g} s ({why})")]

    def benched(self, now: int) -> dict[str, int]:
        """Qubots left out of auctions now, and until when (ns)."""
        return {q: v.benched_until_ns for q, v in sorted(self.qubots.items()) if v.benched_until_ns > now}
