"""`superdense`: two classical bits per qubit sent, over Bell pairs shared through qnet.

The task's qubot is the sender (`Superdense`), the peer decodes (`SuperdenseResponder`):

    sender -> qnet   pair(peer) x k; Z^b1 X^b2 on its half of pair i (message i = 2 b1 + b2);
                     send its halves to the peer over the quantum channel (qnet op `send`)
    sender -> peer   dense.pairs {pairs: [[half that travelled, peer's half], ...]}
    peer   -> qnet   cx(a, b), h(a), measure both: b1 from a, b2 from b
    peer   -> sender dense.done {decoded}

The classical message carries only qubit handles, never the bits: the bits travel in
the qubits.  Like teleport's, these messages carry an HMAC under the peers' QKD key
when they share one.  Without noise every message is recovered.
"""

from __future__ import annotations

from typing import Any

from qubot_fleet.robot.mqcu import Qubot
from qubot_fleet.robot.tasks.base import Estimate, Incoming, Outgoing, Responder, Step, TaskContext
from qubot_fleet.robot.tasks.conversation import Conversation
from qubot_fleet.robot.tasks.teleport import accept, signed
from qubot_fleet.tasks.params import SuperdenseParams
from qubot_fleet.tasks.results import SuperdenseResult

__all__ = ["Superdense", "SuperdenseResponder"]


class Superdense(Conversation[SuperdenseParams]):
    params_type = SuperdenseParams
    qnet_phases = frozenset({"pairs", "encode"})

    def __init__(self, ctx: TaskContext, params: SuperdenseParams) -> None:
        super().__init__(ctx, params)
        self.messages = list(params.messages)
        self.phase = "pairs"

    @classmethod
    def estimate(cls, robot: Qubot, params: SuperdenseParams) -> Estimate:
        return Estimate(start=None, work=5.0)

    def start(self) -> None:
        self._out(
            Outgoing(
                "qnet",
                "ops",
                self.session,
                {
                    "ops": [{"op": "pair", "peer": self.peer, "count": len(self.messages)}],
                    "reply": "dense.qnet",
                    "ref": "pairs",
                },
            )
        )

    def _on(self, msg: Incoming) -> Step | None:
        body = msg.body
        if msg.sender == "qnet" and msg.channel == "dense.qnet":
            if body.get("error"):
                return Step.fail(f"qnet refused {body.get('ref')}: {body.get('error')}: {body.get('detail')}")
            if body.get("ref") == "pairs" and self.phase == "pairs":
                res = body["results"][0]
                self.mine, self.theirs = res["handles"], res["peer_handles"]
                ops: list[dict[str, Any]] = []
                for h, word in zip(self.mine, self.messages):
                    b1, b2 = word >> 1, word & 1
                    if b2:
                        ops.append({"op": "gate", "gate": "x", "handles": [h]})
                    if b1:
                        ops.append({"op": "gate", "gate": "z", "handles": [h]})
                ops.append({"op": "send", "peer": self.peer, "handles": self.mine})
                self._out(Outgoing("qnet", "ops", self.session, {"ops": ops, "reply": "dense.qnet", "ref": "encode"}))
                self.phase = "encode"
            elif body.get("ref") == "encode" and self.phase == "encode":
                lost = body["results"][-1]["lost"]
                self.lost = sum(bool(x) for x in lost)
                pairs = [[a, b] for a, b, gone in zip(self.mine, self.theirs, lost) if not gone]
                self._out(
                    signed(
                        self.ctx.robot,
                        self.ctx.qubot_id,
                        self.peer,
                        "dense.pairs",
                        self.session,
                        {"pairs": pairs, "lost": lost},
                    )
                )
                self.phase = "sent"
            return None
        if msg.sender == self.peer and msg.channel == "dense.done" and self.phase == "sent":
            if not accept(self.ctx.robot, self.ctx.qubot_id, msg)[0]:
                return None
            if body.get("error"):
                return Step.fail(f"peer {self.peer}: {body['error']}")
            lost = self.last_sent[-1].body["lost"] if self.last_sent else []
            sent = [w for w, gone in zip(self.messages, lost) if not gone]
            decoded = [int(x) for x in body["decoded"]]
            return Step.complete(
                SuperdenseResult.model_validate(
                    {
                        "peer": self.peer,
                        "sent": self.messages,
                        "decoded": decoded,
                        "lost": self.lost,
                        "recovered": sum(a == b for a, b in zip(sent, decoded)),
                        "all_recovered": sent == decoded and self.lost == 0,
                        "bits_per_qubit_sent": 2,
                    }
                ).model_dump()
            )
        return None


class SuperdenseResponder(Responder):
    """Decodes: a Bell measurement (CNOT, H, two Z readouts) on the two halves it now holds."""

    def __init__(self, qubot_id: str, robot: Qubot) -> None:
        super().__init__(qubot_id, robot)
        self.asked: dict[tuple[str, str], Outgoing] = {}
        self.answered: dict[tuple[str, str], Outgoing] = {}

    def handle(self, message: Incoming, outbox: list[Outgoing]) -> None:
        memo = (message.sender, message.session)
        if message.channel == "dense.pairs":
            if not accept(self.robot, self.qubot_id, message)[0]:
                return
            if memo in self.answered:
                outbox.append(self.answered[memo])
                return
            if memo in self.asked:
                outbox.append(self.asked[memo])
                return
            try:
                pairs = [(str(a), str(b)) for a, b in message.body["pairs"]]
            except (KeyError, TypeError, ValueError):
                return
            ops: list[dict[str, Any]] = []
            for a, b in pairs:
                ops += [
                    {"op": "gate", "gate": "cx", "handles": [a, b]},
                    {"op": "gate", "gate": "h", "handles": [a]},
                    {"op": "measure", "handles": [a, b]},
                ]
            self.asked[memo] = Outgoing(
                "qnet",
                "ops",
                message.session,
                {
                    "ops": ops or [{"op": "release", "handles": []}],
                    "reply": "dense.qnet",
                    "ref": f"{message.sender}:{message.session}",
                },
            )
            outbox.append(self.asked[memo])
        elif message.channel == "dense.qnet" and message.sender == "qnet":
            sender, _, session = str(message.body.get("ref")).partition(":")
            if (sender, session) not in self.asked:
                return
            del self.asked[(sender, session)]
            if message.body.get("error"):
                body: dict[str, Any] = {"error": f"qnet: {message.body['error']}: {message.body.get('detail')}"}
            else:
                bits = [r["bits"] for r in message.body["results"] if r.get("bits")]
                body = {"decoded": [2 * b1 + b2 for b1, b2 in bits]}
            self.answered[(sender, session)] = signed(self.robot, self.qubot_id, sender, "dense.done", session, body)
            while len(self.answered) > 1000:
                self.answered.pop(next(iter(self.answered)))
            outbox.append(self.answered[(sender, session)])
