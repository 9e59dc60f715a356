"""The dispatcher's watch on its qubots: progress deadlines, strikes and benching.

A holder silent past its deadline loses its attempt and gets a strike; strikes, or runs
of bid requests left unanswered, bench a qubot from auctions for `bench_s` (the rules
are in the dispatcher's docstring). Part of `Dispatcher` (`base.py`).
"""

from __future__ import annotations

from collections.abc import Iterable

from qubot_fleet.contract.messages import Bid
from qubot_fleet.nodes.mainframe.actions import Action, Note
from qubot_fleet.nodes.mainframe.base import NS, DispatcherBase


class Health(DispatcherBase):
    # ---- deadlines and strikes --------------------------------------------------------

    def _overdue(self, now: int) -> list[Action]:
        """Withdraw every attempt whose holder has been silent past its deadline."""
        out: list[Action] = []
        for task_id, heard in list(self._heard.items()):
            rec = self.tasks.get(task_id)
            if rec is None or rec.state not in ("assigned", "underway") or rec.qubot is None:
                self._heard.pop(task_id, None)
                continue
            if (task_id, rec.attempts, "run") in self._sends:
                continue  # not acknowledged yet: the Assignment's own retries rule
            limit = self.config.underway_within_s if rec.state == "assigned" else self.config.progress_every_s
            if now - heard <= int(limit * NS):
                continue
            qubot, attempt = rec.qubot, rec.attempts
            what = "started" if rec.state == "assigned" else "progress"
            self.stats["missed-deadline"] += 1
            out += self._strike(qubot, f"no {what} on {task_id} for {limit:g} s", now)
            out += self._lose(task_id, attempt, qubot, f"{qubot} silent for {limit:g} s (no {what}); withdrawn", now)
            self._queue_send(rec, "cancel", now, qubot=qubot)
        return out + (self._due_sends(now) if out else [])

    def _count_bid_silence(self, asked: Iterable[str], bids: list[Bid], now: int) -> list[Action]:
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

    def _strike(self, qubot: str, why: str, now: int) -> list[Action]:
        view = self._view(qubot)
        view.strikes += 1
        if view.strikes < self.config.strikes_limit:
            return [Note("info", f"{qubot}: strike {view.strikes} of {self.config.strikes_limit} ({why})")]
        return self._bench(qubot, why, now)

    def _bench(self, qubot: str, why: str, now: int) -> list[Action]:
        view = self._view(qubot)
        view.strikes = 0
        view.benched_until_ns = now + int(self.config.bench_s * NS)
        self.stats["benched"] += 1
        return [Note("warning", f"{qubot} left out of auctions for {self.config.bench_s:g} s ({why})")]

    def benched(self, now: int) -> dict[str, int]:
        """Qubots left out of auctions now, and until when (ns)."""
        return {q: v.benched_until_ns for q, v in sorted(self.qubots.items()) if v.benched_until_ns > now}
