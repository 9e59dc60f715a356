"""The link-down rule inside the pure dispatcher, time passed in: a token that goes is
judged `vanish_settle_s` later; back by then it was a blip; gone with every other alive
one, or while the mainframe has no router, it is the link and the attempt is held."""

from __future__ import annotations

from test_dispatcher_rules import MS, Harness, req

SETTLE_MS = 250


def running(h: Harness, *qubots: str) -> dict[str, str]:
    """Each qubot holds one task (acknowledged and started); qubot -> task id."""
    h.appear(*qubots)
    held = {}
    for q in qubots:
        rec, _ = h.submit(req(f"r-{q}", qubot=q))
        h.bids({q: 1.0})
        h.ack(h.sends.pop())
        h.event(rec.task_id, q, 1, "started")
        held[q] = rec.task_id
    return held


def test_a_token_gone_alone_is_judged_after_the_settle_window_and_loses_the_attempt() -> None:
    h = Harness()
    held = running(h, "q01", "q02")
    h.take(h.d.token_gone("q01", h.now))
    h.step(SETTLE_MS - 10)
    assert h.d.get(held["q01"]).state == "underway"  # not judged yet
    h.step(10)
    assert h.d.get(held["q01"]).state == "queued" and h.d.get(held["q02"]).state == "underway"
    assert not h.d.qubots["q01"].alive


def test_a_token_back_within_the_window_was_a_blip() -> None:
    h = Harness()
    held = running(h, "q01", "q02")
    h.take(h.d.token_gone("q01", h.now))
    h.now += 100 * MS
    assert h.d.qubot_appeared("q01", h.now) == []
    h.step(SETTLE_MS * 4)
    assert h.d.get(held["q01"]).state == "underway" and h.d.qubots["q01"].alive


def test_tokens_gone_together_are_the_link_and_hold_their_attempts() -> None:
    h = Harness(hold_s=10.0)
    held = running(h, "q01", "q02")
    h.take(h.d.token_gone("q01", h.now))
    h.now += 20 * MS
    h.take(h.d.token_gone("q02", h.now))
    h.step(SETTLE_MS)
    assert [h.d.get(t).state for t in held.values()] == ["underway", "underway"]
    assert h.d.stats["held"] == 2
    h.sends.clear()
    h.appear("q01")  # back within the lease: the same attempt is re-sent, nothing is lost
    assert [(s.qubot, s.assignment.attempt) for s in h.sends] == [("q01", 1)]


def test_a_token_gone_while_the_router_is_gone_is_the_link() -> None:
    h = Harness(hold_s=10.0)
    held = running(h, "q01", "q02")
    h.d.router_link(True)
    h.d.router_link(False)
    h.take(h.d.token_gone("q01", h.now))
    h.step(SETTLE_MS)
    assert h.d.get(held["q01"]).state == "underway" and h.d.stats["held"] == 1
    h.d.router_link(True)
    h.take(h.d.token_gone("q02", h.now))
    h.step(SETTLE_MS)
    assert h.d.get(held["q02"]).state == "queued"  # the link is up: q02 alone is lost
