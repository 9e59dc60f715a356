"""`teleport`: send a qubit state to a peer over a Bell pair from qnet and two classical bits.

The task's qubot is the sender (`Teleport`), the peer answers with `TeleportResponder`.
All quantum operations are qnet ops on qubits qnet holds (messages to `qnet`):

    sender -> qnet   prepare(state), pair(peer)          the message qubit, a Bell pair
    sender -> qnet   cx(msg, mine), h(msg), measure both  the Bell measurement: m1, m2
    sender -> peer   tele.bits {pair, m1, m2, reference}  HMAC-SHA256 under the QKD key
                                                          when the two share one
    peer   -> qnet   x^m2, z^m1 on its half, fidelity vs the prepared state, release
    peer   -> sender tele.done {fidelity}                 (authenticated the same way)

The fidelity is computed by qnet, which alone knows the state that was sent: 1 without
noise, 1 - p/2 over pairs depolarized with p.  A peer that holds a key for the sender
rejects (logs and counts) any tele.* message whose MAC is missing or wrong.
"""

from __future__ import annotations

import logging
from typing import Any

from qubot_fleet.robot.mqcu import Qubot
from qubot_fleet.robot.tasks.base import Estimate, Incoming, Outgoing, Responder, Step, TaskContext
from qubot_fleet.robot.tasks.conversation import Conversation
from qubot_fleet.robot.tasks.qkd.keys import keystore, mac_of, verify_mac
from qubot_fleet.tasks.params import TeleportParams
from qubot_fleet.tasks.results import TeleportResult

__all__ = ["Teleport", "TeleportResponder", "signed"]

log = logging.getLogger("qubot_fleet.comms")


def signed(robot: Qubot, me: str, to: str, channel: str, session: str, body: dict[str, Any]) -> Outgoing:
    """An Outgoing with an HMAC under the key shared with `to`, if there is one."""
    entry = keystore(robot).get(to)
    if entry is None:
        return Outgoing(to, channel, session, body)
    body = dict(body, mac_key_id=entry[0])
    return Outgoing(to, channel, session, body, mac=mac_of(entry[1], me, to, channel, session, body))


def accept(robot: Qubot, me: str, msg: Incoming) -> tuple[bool, bool]:
    """(accepted, authenticated): with a key for the sender a valid MAC is required;
    without one the message is accepted as unauthenticated."""
    store = keystore(robot)
    if store.get(msg.sender) is None:
        return True, False  # no key shared (yet, or lost in a restart): nothing to check against
    ok = verify_mac(store, me, msg.sender, msg.channel, msg.session, msg.body, msg.mac)
    return ok, ok


class Teleport(Conversation[TeleportParams]):
    params_type = TeleportParams
    qnet_phases = frozenset({"setup", "bsm"})

    def __init__(self, ctx: TaskContext, params: TeleportParams) -> None:
        super().__init__(ctx, params)
        self.state = [list(pair) for pair in params.state]  # the qnet op's JSON form
        self.phase = "setup"
        self.result: dict[str, Any] = {"peer": self.peer}

    @classmethod
    def estimate(cls, robot: Qubot, params: TeleportParams) -> Estimate:
        return Estimate(start=None, work=5.0)

    def _qnet(self, ref: str, ops: list[dict[str, Any]]) -> None:
        self._out(Outgoing("qnet", "ops", self.session, {"ops": ops, "reply": "tele.qnet", "ref": ref}))

    def start(self) -> None:
        self._qnet("setup", [{"op": "prepare", "state": self.state}, {"op": "pair", "peer": self.peer}])

    def _on(self, msg: Incoming) -> Step | None:
        body = msg.body
        if msg.sender == "qnet" and msg.channel == "tele.qnet":
            if body.get("error"):
                return Step.fail(f"qnet refused {body.get('ref')}: {body.get('error')}: {body.get('detail')}")
            res = body["results"]
            if body.get("ref") == "setup" and self.phase == "setup":
                self.msg_handle = res[0]["handles"][0]
                self.mine, self.theirs = res[1]["handles"][0], res[1]["peer_handles"][0]
                self._qnet(
                    "bsm",
                    [
                        {"op": "gate", "gate": "cx", "handles": [self.msg_handle, self.mine]},
                        {"op": "gate", "gate": "h", "handles": [self.msg_handle]},
                        {"op": "measure", "handles": [self.msg_handle, self.mine]},
                    ],
                )
                self.phase = "bsm"
            elif body.get("ref") == "bsm" and self.phase == "bsm":
                m1, m2 = res[2]["bits"]
                self.result["bits"] = [m1, m2]
                out = signed(
                    self.ctx.robot,
                    self.ctx.qubot_id,
                    self.peer,
                    "tele.bits",
                    self.session,
                    {"pair": self.theirs, "m1": m1, "m2": m2, "reference": self.msg_handle},
                )
                self.result["authenticated"] = out.mac is not None
                self._out(out)
                self.phase = "sent"
            return None
        if msg.sender == self.peer and msg.channel == "tele.done" and self.phase == "sent":
            ok, authed = accept(self.ctx.robot, self.ctx.qubot_id, msg)
            if not ok:
                return None
            if body.get("error"):
                return Step.fail(f"peer {self.peer}: {body['error']}")
            self.result.update(
                fidelity=body["fidelity"],
                peer_authenticated=bool(body.get("authenticated")),
                peer_rejected=body.get("rejected", {}),
                reply_authenticated=authed,
                resent=self.resent,
            )
            return Step.complete(TeleportResult.model_validate(self.result).model_dump())
        return None


class TeleportResponder(Responder):
    """The receiving side: corrections on its half, fidelity check by qnet, answer."""

    def __init__(self, qubot_id: str, robot: Qubot) -> None:
        super().__init__(qubot_id, robot)
        self.pending: dict[str, tuple[str, str, bool]] = {}  # ref -> (sender, session, authenticated)
        self.asked: dict[tuple[str, str], Outgoing] = {}  # (sender, session) -> our qnet request
        self.answered: dict[tuple[str, str], Outgoing] = {}  # (sender, session) -> our tele.done
        self.count = 0

    def handle(self, message: Incoming, outbox: list[Outgoing]) -> None:
        if message.channel == "tele.bits":
            ok, authed = accept(self.robot, self.qubot_id, message)
            if not ok:
                return
            memo = (message.sender, message.session)
            if memo in self.answered:  # a repeat: the sender missed our answer
                outbox.append(self.answered[memo])
                return
            if memo in self.asked:  # a repeat while qnet has not answered: ask again (qnet memoises)
                outbox.append(self.asked[memo])
                return
            b = message.body
            try:
                handle, m1, m2, ref = str(b["pair"]), int(b["m1"]), int(b["m2"]), str(b["reference"])
            except (KeyError, TypeError, ValueError) as exc:
                log.warning("bad tele.bits from %s: %s", message.sender, exc)
                return
            ops: list[dict[str, Any]] = []
            if m2:
                ops.append({"op": "gate", "gate": "x", "handles": [handle]})
            if m1:
                ops.append({"op": "gate", "gate": "z", "handles": [handle]})
            ops += [{"op": "fidelity", "handles": [handle], "reference": ref}, {"op": "release", "handles": [handle]}]
            self.count += 1
            tag = f"t{self.count}"
            self.pending[tag] = (message.sender, message.session, authed)
            self.asked[memo] = Outgoing("qnet", "ops", message.session, {"ops": ops, "reply": "tele.qnet", "ref": tag})
            outbox.append(self.asked[memo])
        elif message.channel == "tele.qnet" and message.sender == "qnet":
            entry = self.pending.pop(str(message.body.get("ref")), None)
            if entry is None:
                return
            sender, session, authed = entry
            body: dict[str, Any] = {"authenticated": authed, "rejected": dict(keystore(self.robot).rejected)}
            if message.body.get("error"):
                body["error"] = f"qnet: {message.body.get('error')}: {message.body.get('detail')}"
            else:
                body["fidelity"] = float(message.body["results"][-2]["fidelity"])
                log.info("teleport from %s received, fidelity %.6f", sender, body["fidelity"])
            done = signed(self.robot, self.qubot_id, sender, "tele.done", session, body)
            self.asked.pop((sender, session), None)
            self.answered[(sender, session)] = done
            while len(self.answered) > 1000:
                self.answered.pop(next(iter(self.answered)))
            outbox.append(done)
