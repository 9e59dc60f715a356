"""The mainframe's rules: the task lifecycle and the batch auction as a pure state machine
(events in with `now`, actions out), below the nodes; `dispatcher.py` is the way in.

The rules, in the order a task meets them (each part's module says how it keeps its own):
- A repeated `request_id` with the same body returns the existing task; nothing new is
  queued. With another body it is a `RequestConflict` naming both.
- Queued tasks are served by priority (higher first), then first come first served.
  A round starts the moment a task is queued and a qubot is free: rounds run side by
  side, each on qubots and tasks no other open round has, so a task arriving while a
  round waits for its bids is priced at once by the qubots that round did not ask. A
  task no qubot takes right now waits `rebid_s` and the next eligible tasks are tried,
  so a pinned or unplaceable task never blocks the queue.
- Batch auction (`auction.py`, `hungarian.py`): a round takes the first eligible queued
  tasks in that order, at most one per free qubot and at most `batch_max` (64, the
  contract's `BATCH_MAX`; 1 is the old one-task-at-a-time auction), and asks every free
  alive qubot at once, one query each (its `bids` key), for its costs of all the round's
  tasks it may have; bids arriving within the window count, and the window closes as
  soon as every asked qubot has answered. The award is a minimum-cost matching of tasks
  to qubots: the most tasks placed, then the least total cost, one priority level at a
  time from the highest (a higher-priority task is never left unplaced for a lower one a
  qubot could have taken instead); ties are deterministic (qubots in id order: for one
  task the lowest id wins; of tasks wanting one qubot at equal cost, the older gets it,
  so tasks pinned to one qubot run in submission order). Qubots this dispatcher knows to
  hold a task are not asked, nor benched ones, nor a task's peer for that task (the
  other end of a qkd/teleport/superdense task cannot run it: asked, it would bid, win
  and refuse, for ever). A task outbid in its round (its bidders won other tasks) keeps
  its place for the next round; one that had bids and still was not placed (its bidders
  won nothing) waits `rebid_s` like a task nobody bid for. A round whose award cannot be
  computed is counted (`round-failed`) and its tasks wait `rebid_s`: never a hot loop.
  While the node takes in what was already waiting together (submits, tokens, events) it
  holds rounds (`hold_rounds`) and then ticks once, so a burst is priced in one round,
  not one round per arrival; nothing waits for more to arrive.
- The award makes the record `assigned` with `attempts` + 1 (so `attempts` is the number
  of the current attempt, and the Assignment's `attempt`) and sends the Assignment,
  retried every `assign_retry_s` until an Ack comes (the qubot makes repeats idempotent).
  An award the qubot refuses did not run: `attempts` goes back, so it counts awards that
  ran. A refusal for a lasting reason (anything but "busy") counts toward the task's
  limit instead: after `refusal_limit` of them the task fails with their reasons.
- A task that every qubot asked declines for a lasting reason (anything but "busy": an
  unknown kind, an unreachable goal) in `hard_decline_limit` rounds in a row spanning
  at least `unplaceable_s` fails with their reasons, instead of waiting forever.
- A pinned task (`qubot` in the request) is priced by that qubot only, and only while
  it is alive and free.
- A qubot's liveliness token going returns its assigned/underway tasks to `queued`; the
  next award is attempt `attempts` + 1. A task whose lost attempt was its
  `max_attempts`-th becomes `failed` with the reason.
- Cancel works in every non-final state; a task a qubot holds is also withdrawn from it
  with Assignment op=cancel (retried until acknowledged or the qubot is gone).
- TaskEvents whose (qubot, attempt) is not the record's current holder are stale: they
  are counted and noted, never applied. Every transition appends to `history`.
- A broken link is not a dead qubot (`links.py`): a token that goes is judged
  `vanish_settle_s` later (back by then, it was a blip and nothing happens); when it
  went with others (all the alive ones, two at least) or while the mainframe's own link
  to the router is down, its holder's attempt is held, not requeued: the
  Assignment is re-sent when the token comes back (the qubot acknowledges it as a
  duplicate, and re-sends its final event if it finished meanwhile), and only if it
  does not come back within `hold_s` is the attempt lost. A blip shorter than that
  costs no attempt and runs nothing twice.
- Progress deadline: an awarded attempt whose Assignment was acknowledged must report
  `started` within `underway_within_s`, and then some event (qubots send `progress`
  every few seconds) at least every `progress_every_s`; a silent holder's attempt is
  withdrawn with op=cancel and the task requeued (it counts as a lost attempt).
- Strikes: a missed deadline is a strike; `strikes_limit` strikes, or
  `silent_bids_limit` bid requests in a row left unanswered within the window (in
  rounds another qubot did answer), bench the
  qubot for `bench_s` (left out of auctions, `status` shows it); an event from it clears
  its strikes, a bid its run of silences.
- A task that fails withdraws every attempt that may still be running (op=cancel to each
  alive qubot an earlier attempt was awarded to: a partition can leave several running).
- Memory stays flat however many tasks have run (`taskbook.py`: final records beyond
  `keep_final` are read back from the `archive`, the ledger).
- One exception, a late completion: a `completed` event from an earlier attempt that
  really was awarded to that qubot (e.g. it was cut off by a partition, its task was
  requeued, and it finished anyway) is accepted while the task is not final. The work
  is done, so running it again would only be waste: the record becomes `completed`
  with that result (history keeps both attempts), and the attempt now under way
  elsewhere is withdrawn with op=cancel. Its own later events are then stale.
"""
