"""Batch auctions in the pure dispatcher: one round prices many tasks, one query per
qubot, and the award is a minimum-cost matching that keeps priorities, pins, peers and
declines as they were. Time is driven by hand (`Harness.now`)."""

from __future__ import annotations

from test_dispatcher_rules import MS, Harness, of, peer_req, req

from qubot_fleet.contract.messages import Bid
from qubot_fleet.dispatch.actions import QueryBids


def answer(h: Harness, costs: dict[tuple[str, str], float | None], reason: str = "busy"):
    """Answer the oldest round: costs[(task, qubot)], None a decline; unnamed pairs of the
    round are declined 'busy'. Returns the round answered."""
    rnd = h.auctions.pop(0)
    bids = []
    for q, tasks in rnd.asks:
        for t in tasks:
            c = costs.get((t, q))
            bids.append(Bid(task_id=t, qubot=q, cost=c, declined=c is None, reason=reason if c is None else "busy"))
    bids += [  # bids nobody asked for: they must not count
        Bid(task_id=t, qubot=q, cost=c)
        for (t, q), c in costs.items()
        if c is not None and t not in dict(rnd.asks).get(q, ())
    ]
    h.now += 200 * MS
    h.take(h.d.bids_collected(rnd.auction, bids, h.now))
    return rnd


def queue_behind_a_round(h: Harness, *rids: str, **kw) -> list[str]:
    """Submit `rids` while the first one's round is in flight, then let that round pass
    (all decline 'busy'): the next round holds the others, in one go."""
    first, _ = h.submit(req("hold"))
    ids = [h.submit(req(r, **kw))[0].task_id for r in rids]
    answer(h, {})
    assert h.d.get(first.task_id).state == "queued"
    return ids


def holders(h: Harness, ids: list[str]) -> dict[str, str | None]:
    return {t: h.d.get(t).qubot for t in ids}


def test_a_burst_is_priced_in_one_round_and_matched_at_least_total_cost() -> None:
    h = Harness()
    h.appear("q01", "q02", "q03")
    a, b, c = queue_behind_a_round(h, "a", "b", "c")
    rnd = h.auctions[0]
    assert isinstance(rnd, QueryBids) and [t.task_id for t in rnd.tasks] == [a, b, c]
    assert rnd.asks == (("q01", (a, b, c)), ("q02", (a, b, c)), ("q03", (a, b, c)))  # one query per qubot
    assert all(t.history == [] for t in rnd.tasks)
    # one at a time in order would give a->q01 (1), b->q02 (2), c->q03 (20): 23
    costs = {(a, "q01"): 1, (a, "q02"): 2, (a, "q03"): 3, (b, "q01"): 1, (b, "q02"): 2, (b, "q03"): 30}
    costs |= {(c, "q01"): 2, (c, "q02"): 20, (c, "q03"): 20}
    answer(h, costs)
    got = holders(h, [a, b, c])
    assert sorted(got.values()) == ["q01", "q02", "q03"]
    assert sum(costs[(t, q)] for t, q in got.items()) == 3 + 2 + 2  # a->q03, b->q02, c->q01
    assert "in a round of 3 tasks" in h.d.get(a).history[-1].note
    assert {s.qubot for s in h.sends} == {"q01", "q02", "q03"}


def test_a_round_takes_at_most_one_task_per_free_qubot_in_queue_order() -> None:
    h = Harness()
    h.appear("q01", "q02")
    ids = queue_behind_a_round(h, "a", "b", "c", "d")
    assert [t.task_id for t in h.auctions[0].tasks] == ids[:2]  # the held one waits its rebid
    single = Harness(batch_max=1)
    single.appear("q01", "q02")
    queue_behind_a_round(single, "a", "b")
    assert len(single.auctions[0].tasks) == 1  # --auction single: one task per round


def test_a_higher_priority_task_is_never_left_for_a_cheaper_lower_one() -> None:
    h = Harness()
    h.appear("q01", "q02")
    h.submit(req("hold"))
    low, _ = h.submit(req("low", priority=2))
    high, _ = h.submit(req("high", priority=8))
    answer(h, {})
    rnd = h.auctions[0]
    assert [t.task_id for t in rnd.tasks][:1] == [high.task_id]  # served by priority
    # only q01 can take either (q02 declines both for good): the cheap low one must wait
    answer(h, {(low.task_id, "q01"): 1.0, (high.task_id, "q01"): 9.0}, reason="goal unreachable")
    assert h.d.get(high.task_id).qubot == "q01" and h.d.get(low.task_id).state == "queued"


def test_pins_and_peers_in_a_batch() -> None:
    h = Harness()
    h.appear("q01", "q02", "q03")
    h.submit(req("hold"))
    pinned, _ = h.submit(req("pinned", qubot="q02"))
    peer, _ = h.submit(peer_req("peer", "q01"))
    free, _ = h.submit(req("free"))
    answer(h, {})
    asks = dict(h.auctions[0].asks)
    assert pinned.task_id in asks["q02"] and pinned.task_id not in asks["q01"] + asks["q03"]
    assert peer.task_id not in asks["q01"] and peer.task_id in asks["q02"] and peer.task_id in asks["q03"]
    # unasked bids are cheapest and must not count: q01 on the pinned task and on its own peer task
    costs = {(pinned.task_id, "q01"): 0.0, (peer.task_id, "q01"): 0.0, (pinned.task_id, "q02"): 5.0}
    costs |= {(peer.task_id, "q02"): 1.0, (peer.task_id, "q03"): 4.0, (free.task_id, "q01"): 3.0}
    costs |= {(free.task_id, "q02"): 1.0, (free.task_id, "q03"): 1.0}
    answer(h, costs)
    got = holders(h, [pinned.task_id, peer.task_id, free.task_id])
    assert got[pinned.task_id] == "q02" and got[peer.task_id] == "q03" and got[free.task_id] == "q01"


def test_lasting_declines_in_a_batch_fail_that_task_only() -> None:
    h = Harness(hard_decline_limit=3, unplaceable_s=1.0, rebid_s=0.5)
    h.appear("q01", "q02")
    bad, good = queue_behind_a_round(h, "bad", "good")
    answer(h, {(good, "q01"): 2.0}, reason="goal unreachable")  # every other pair declined for good
    assert h.d.get(good).qubot == "q01" and h.d.get(bad).state == "queued"
    for _ in range(10):
        if h.d.get(bad).state == "failed":
            break
        h.now += 600 * MS
        h.step(1)
        while h.auctions:
            answer(h, {}, reason="goal unreachable")
    rec = h.d.get(bad)
    assert rec.state == "failed" and "no qubot can do this task" in (rec.error or "")
    assert "q02: goal unreachable" in (rec.error or "")
    assert h.d.get(good).state == "assigned"  # the task beside it in its round was placed


def test_equal_bids_go_to_the_lowest_id_and_the_same_bids_give_the_same_award() -> None:
    runs = []
    for _ in range(2):
        h = Harness()
        h.appear("q03", "q01", "q02")
        ids = queue_behind_a_round(h, "a", "b")
        answer(h, {(t, q): 4.0 for t in ids for q in ("q01", "q02", "q03")})
        runs.append(holders(h, ids))
    assert runs[0] == runs[1] and sorted(runs[0].values()) == ["q01", "q02"]
    assert of(h.d.tick(h.now), QueryBids) == []  # q03 free, nothing queued but the held one
