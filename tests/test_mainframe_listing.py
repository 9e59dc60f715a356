"""A task list always fits the contract's 1 MiB payload limit (no network)."""

from __future__ import annotations

from qubot_fleet.contract import messages as m
from qubot_fleet.contract.codec import MAX_PAYLOAD, encode
from qubot_fleet.nodes.mainframe.queries import fit_listing

T0 = 1_700_000_000_000_000_000


def record(i: int, history: int) -> m.TaskRecord:
    steps = [m.TaskTransition(state="queued", stamp_ns=T0 + i, note="submitted")]
    steps += [
        m.TaskTransition(state="assigned", stamp_ns=T0 + i + k, qubot="q01", attempt=k, note="x" * 200)
        for k in range(1, history)
    ]
    return m.TaskRecord(
        task_id=f"t{i:05d}",
        request_id=f"r{i}",
        kind="navigate",
        params={"goal": [1, 1]},
        state="queued",
        created_ns=T0 + i,
        updated_ns=T0 + i,
        history=steps,
    )


def test_a_small_list_is_left_alone() -> None:
    listing = m.TaskList(tasks=[record(i, 3) for i in range(10)], stamp_ns=T0)
    assert fit_listing(listing) == listing


def test_histories_go_first_then_the_oldest_tasks() -> None:
    big = m.TaskList(tasks=[record(i, 12) for i in range(1000)], stamp_ns=T0)
    assert len(encode(big)) > MAX_PAYLOAD
    fitted = fit_listing(big)
    assert len(encode(fitted)) <= MAX_PAYLOAD
    assert len(fitted.tasks) == 1000 and all(len(t.history) == 1 for t in fitted.tasks)

    huge = m.TaskList(
        tasks=[record(i, 1).model_copy(update={"result": {"pad": "p" * 900}}) for i in range(3000)],
        stamp_ns=T0,
    )
    fitted = fit_listing(huge)
    assert len(encode(fitted)) <= MAX_PAYLOAD and 0 < len(fitted.tasks) < 3000
    assert fitted.tasks[-1].task_id == huge.tasks[-1].task_id  # the newest are kept
