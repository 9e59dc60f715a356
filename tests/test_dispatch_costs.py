"""Auction arithmetic that no bid can break: costs are finite and capped in the contract,
the matching stays finite whatever finite costs it is given, a round that fails is
counted and priced again only after a wait, and equal costs go to the older task.

Pure tests for the contract, the matcher and the dispatcher; the last test runs real
processes: hostile raw qubots (tests/faults_raw_qubot.py `huge`) bidding near the
largest float and Infinity through the mesh, beside a real qubot.
"""

from __future__ import annotations

import itertools
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, Processes, Supervised, start_router, wait_until
from faults_harness import mainframe_sees, observe, start_mainframe, start_qubot, submit, wait_task
from test_dispatcher_batch import answer, queue_behind_a_round
from test_dispatcher_rules import Harness, req

from qubot_fleet.contract import messages as m
from qubot_fleet.contract.codec import DecodeError, decode
from qubot_fleet.contract.keys import Keys
from qubot_fleet.dispatch import auction
from qubot_fleet.dispatch.hungarian import match_by_level, min_cost_matching
from qubot_fleet.mesh import rpc
from qubot_fleet.mesh.session import MeshOptions, open_session

KEYS = Keys("default")
CAP = m.Bid.model_json_schema()["properties"]["cost"]["anyOf"][0]["maximum"]  # the contract's cap


# ---- the contract ----------------------------------------------------------------------


def test_a_bid_cost_is_finite_and_capped_in_the_contract() -> None:
    assert CAP == 1e12
    assert m.Bid(task_id="t1", qubot="q01", cost=CAP).cost == CAP
    for bad in (float("inf"), float("nan"), CAP * 10, -1.0):
        with pytest.raises(ValueError):
            m.Bid(task_id="t1", qubot="q01", cost=bad)
    for raw in ("Infinity", "NaN", "1.7e308", "-Infinity"):
        with pytest.raises(DecodeError, match="cost"):
            decode(f'{{"task_id": "t1", "qubot": "q01", "cost": {raw}}}'.encode(), m.Bid)


# ---- the matcher -----------------------------------------------------------------------


def brute(cost: np.ndarray) -> tuple[int, float, tuple[bool, ...]]:
    """The best partial injection by (most placed, least total, older tasks placed first):
    the key is (-placed, total, which rows are left unplaced, oldest row first)."""
    n, m_ = cost.shape
    best: tuple[int, float, tuple[bool, ...]] | None = None
    for got in itertools.product([None, *range(m_)], repeat=n):
        cols = [c for c in got if c is not None]
        if len(cols) != len(set(cols)) or any(not np.isfinite(cost[r, c]) for r, c in enumerate(got) if c is not None):
            continue
        key = key_of(cost, list(got))
        best = key if best is None or key < best else best
    assert best is not None
    return best


def key_of(cost: np.ndarray, got: list[int | None]) -> tuple[int, float, tuple[bool, ...]]:
    total = float(sum(cost[r, c] for r, c in enumerate(got) if c is not None))
    return (-sum(c is not None for c in got), total, tuple(c is None for c in got))


@pytest.mark.parametrize("seed", range(3))
def test_equal_costs_go_to_the_older_task(seed: int) -> None:
    """Small integer costs (ties everywhere): the matching is the brute-force optimum and,
    among optimal ones, places the oldest rows (rows are queue order)."""
    rng = np.random.default_rng(seed)
    for _ in range(400):
        n, m_ = int(rng.integers(1, 5)), int(rng.integers(1, 5))
        cost = rng.integers(0, 3, size=(n, m_)).astype(float)
        cost[rng.random((n, m_)) < rng.choice([0.0, 0.3, 0.6])] = np.inf
        assert key_of(cost, min_cost_matching(cost)) == brute(cost), cost
    assert min_cost_matching(np.array([[3.0], [3.0], [3.0]])) == [0, None, None]  # one qubot: the oldest task
    assert match_by_level([5, 5], np.array([[2.0], [2.0]])) == [0, None]


def test_costs_whose_sum_overflows_still_match() -> None:
    """Bids near the largest float: every sum of them overflows, the matching does not."""
    top = np.finfo(float).max
    cost = np.array([[top, top * 0.5, np.inf], [top, top, top * 0.25], [top * 0.75, 1.0, top]])
    got = min_cost_matching(cost)
    scaled = np.ldexp(cost, -1000)  # the same problem where sums are finite
    assert key_of(scaled, got) == brute(scaled)
    assert got == [0, 2, 1]  # 1.25 top + 1: the 1.0 and the quarter, not three halves
    assert min_cost_matching(np.array([[top, top], [top, top]])) == [0, 1]  # placed, in order
    assert match_by_level([1, 1, 1], np.full((3, 2), top)) == [0, 1, None]
    # a bid that overflows next to small ones still loses to them, and small ones keep their order
    assert min_cost_matching(np.array([[top, 2.0], [1.0, top]])) == [1, 0]


# ---- the dispatcher --------------------------------------------------------------------


def test_a_round_whose_award_fails_is_counted_and_priced_again_after_a_wait(monkeypatch) -> None:
    h = Harness(rebid_s=0.5)
    h.appear("q01", "q02")
    t = h.submit(req("a"))[0].task_id

    def broken(recs, costs):  # e.g. arithmetic a bid broke
        raise ValueError("no finite augmenting path")

    monkeypatch.setattr(auction, "award", broken)
    answer(h, {(t, "q01"): 1.0, (t, "q02"): 2.0})
    assert h.d.stats["round-failed"] == 1 and h.d.get(t).state == "queued"
    assert not h.auctions and not h.d.open_rounds(), "priced again at once: a hot loop"
    h.step(400)
    assert not h.auctions
    monkeypatch.undo()
    h.step(150)  # past the wait
    assert [x.task_id for x in h.auctions[0].tasks] == [t]
    answer(h, {(t, "q01"): 1.0, (t, "q02"): 2.0})
    assert h.d.get(t).qubot == "q01"


def test_a_task_with_bids_nobody_won_waits_its_rebid(monkeypatch) -> None:
    """Bids the award did not use while none of its bidders won anything (an award that
    places nothing) are not 'outbid': the task waits `rebid_s`, it is not priced again
    at once."""
    h = Harness(rebid_s=0.5)
    h.appear("q01", "q02")
    t = h.submit(req("a"))[0].task_id
    monkeypatch.setattr(auction, "award", lambda recs, costs: [])
    answer(h, {(t, "q01"): 1.0})
    assert h.d.get(t).state == "queued" and not h.auctions, "priced again at once: a hot loop"
    monkeypatch.undo()
    h.step(510)
    assert [x.task_id for x in h.auctions[0].tasks] == [t]


def test_tasks_pinned_to_one_qubot_run_in_submission_order() -> None:
    h = Harness()
    h.appear("q01", "q02")
    first, second = queue_behind_a_round(h, "p1", "p2", qubot="q01")
    rnd = h.auctions[0]
    assert [x.task_id for x in rnd.tasks] == [first, second]  # both in the round, one qubot
    answer(h, {(first, "q01"): 5.0, (second, "q01"): 5.0})
    assert (h.d.get(first).state, h.d.get(second).state) == ("assigned", "queued")


# ---- real processes --------------------------------------------------------------------


def huge_bidder(procs: Processes, qubot: str, cost: str, mesh: list[str]) -> Supervised:
    argv = [sys.executable, str(ROOT / "tests" / "faults_raw_qubot.py"), "--id", qubot, "--mode", "huge"]
    return procs.command([*argv, "--cost", cost, *mesh], qubot)


@pytest.mark.slow
def test_hostile_bids_near_the_largest_float_and_infinity_do_not_stall_dispatch(
    procs: Processes, tmp_path: Path
) -> None:
    """q08 and q09 bid 1.7e308 on everything (two of them made a round's costs sum to
    infinity and the matcher raise, for ever), q07 bids Infinity (it passed `ge=0` and
    spun the auction). Their bids are refused and counted; the real qubot q01 takes
    every task; a task only q07 may price waits its rebid between rounds, no hot loop."""
    router = start_router(procs)
    q01 = start_qubot(procs, "q01", "0,0", ["-m", "client", *router.mesh_args])
    hostile = {
        "q07": huge_bidder(procs, "q07", "Infinity", router.mesh_args),
        "q08": huge_bidder(procs, "q08", "1.7e308", router.mesh_args),
        "q09": huge_bidder(procs, "q09", "1.7e308", router.mesh_args),
    }
    mf = start_mainframe(procs, tmp_path / "fleet.db", router.mesh_args)
    with open_session(MeshOptions(mode="peer", connect=[router.endpoint])) as session:
        heard, subs = observe(session)
        mf.wait_for("mainframe ready", timeout=60)
        q01.wait_for("qubot q01 ready", timeout=60)
        for q, child in hostile.items():
            child.wait_for(f"raw qubot {q} ready", timeout=60)
        mainframe_sees(heard, {"q01", *hostile})
        for goal in ((0, 1), (0, 0)):
            rec = wait_task(session, submit(session, goal).task_id, lambda r: r.state in m.FINAL_STATES, 20, "final")
            assert rec.state == "completed" and rec.qubot == "q01", rec.history
        pinned = submit(session, (0, 1), qubot="q07")
        since = time.monotonic()
        asked_before = hostile["q07"].line_count
        time.sleep(3.0)
        assert wait_task(session, pinned.task_id, lambda r: True).state == "queued"  # no usable bid
        rpc.call(session, KEYS.mainframe_cancel(pinned.task_id), m.TaskRecord, timeout=5)
        rounds = [x for x in hostile["q07"].lines(asked_before) if x.startswith("bids ")]
        assert 2 <= len(rounds) <= 12, f"{len(rounds)} rounds in 3 s for a task only q07 may price"
        state = wait_until(lambda: heard.mainframe_states(since + 1.5)[-1:], 5, "a heartbeat")[0]
        print(f"\nrejected: {state.rejected}")
        assert "handler-failed" not in state.rejected and "round-failed" not in state.rejected
        assert 3 <= state.rejected.get("bad-bid", 0) <= 40, state.rejected  # counted, at rebid pace
        for sub in subs:
            sub.undeclare()
