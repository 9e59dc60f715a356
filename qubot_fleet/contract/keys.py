"""Build and parse the contract's key expressions; the one place that spells them.

Ids (qubots, tasks, fleets) match `tasks.params.ID_PATTERN`, so an id can never carry a
`/`, a `*` or a `$` into a key and widen what it matches.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from qubot_fleet.tasks.params import ID_PATTERN, is_id

ROOT = "qf"
DEFAULT_FLEET = "default"
_CHANNEL_RE = re.compile(r"^[a-z0-9][a-z0-9_.-]{0,62}$")
# qcomm channels of the simulated quantum channel: a sender puts qubits on `qtx`
# (qnet listens), qnet delivers them, after loss/noise/Eve, on `qrx` to the receiver.
QUANTUM_TX = "qtx"
QUANTUM_RX = "qrx"


class BadKey(ValueError):
    """A key expression or id that the contract does not allow."""


def check_id(value: str, what: str = "id") -> str:
    if not is_id(value):
        raise BadKey(f"invalid {what} {value!r}: must match {ID_PATTERN}")
    return value


def check_link(text: str, flag: str = "--eavesdrop") -> tuple[str, str]:
    """`FROM,TO`: two different qubot ids (qnet's eavesdropped link), or BadKey saying so."""
    parts = [p.strip() for p in text.split(",")]
    if len(parts) != 2 or parts[0] == parts[1]:
        raise BadKey(f"{flag} wants FROM,TO (two different qubot ids), got {text!r}")
    return check_id(parts[0], f"qubot id in {flag}"), check_id(parts[1], f"qubot id in {flag}")


def fleet_key(fleet: str, rest: str) -> str:
    """`qf/<fleet>/<rest>`, the fleet not checked: a recording's own topics (family
    channels, the liveliness log) sit under the fleet's base, so one `qf/<fleet>/**`
    filter keeps them with the samples they hold, whatever fleet name a file carries."""
    return f"{ROOT}/{fleet}/{rest}"


def is_fleet_key(key: str) -> bool:
    """A key under the contract's root (of any fleet)."""
    return str(key).startswith(f"{ROOT}/")


def below_fleet(key: str) -> str:
    """The part of a key below `qf/<fleet>/` (`qubot/q01`, a log line's short name); a
    key outside the contract unchanged."""
    return str(key).split("/", 2)[-1] if is_fleet_key(key) else str(key)


def with_fleet(key: str, fleet: str | None) -> str:
    """`qf/<any>/rest` -> `qf/<fleet>/rest` (a recording played into another fleet);
    other keys, and every key when fleet is None, unchanged."""
    if not fleet or not is_fleet_key(key):
        return key
    parts = key.split("/", 2)
    return fleet_key(fleet, parts[2]) if len(parts) == 3 else key


def _chunk(value: str, what: str) -> str:
    if not isinstance(value, str) or not _CHANNEL_RE.match(value):
        raise BadKey(f"invalid {what} {value!r}: must match {_CHANNEL_RE.pattern}")
    return value


@dataclass(frozen=True)
class Keys:
    """Key builders for one fleet: `Keys("default").qubot_state("q01")`."""

    fleet: str = DEFAULT_FLEET

    def __post_init__(self) -> None:
        check_id(self.fleet, "fleet")

    @property
    def base(self) -> str:
        return f"{ROOT}/{self.fleet}"

    # qubots
    def qubot_token(self, qubot: str) -> str:
        return f"{self.base}/qubot/{check_id(qubot, 'qubot id')}"

    def qubot_state(self, qubot: str) -> str:
        return f"{self.qubot_token(qubot)}/state"

    def qubot_sensor(self, qubot: str, sensor: str) -> str:
        return f"{self.qubot_token(qubot)}/sensor/{_chunk(sensor, 'sensor')}"

    def qubot_event(self, qubot: str) -> str:
        return f"{self.qubot_token(qubot)}/event"

    def qubot_bid(self, qubot: str) -> str:
        return f"{self.qubot_token(qubot)}/bid"

    def qubot_bids(self, qubot: str) -> str:
        """A batch auction's round: BidRequest in, Bids out."""
        return f"{self.qubot_token(qubot)}/bids"

    def qubot_assign(self, qubot: str) -> str:
        return f"{self.qubot_token(qubot)}/assign"

    def qubot_traffic(self, qubot: str) -> str:
        return f"{self.qubot_token(qubot)}/traffic"

    # mainframe
    @property
    def mainframe_token(self) -> str:
        return f"{self.base}/mainframe"

    @property
    def mainframe_submit(self) -> str:
        return f"{self.base}/mainframe/submit"

    @property
    def mainframe_tasks(self) -> str:
        return f"{self.base}/mainframe/tasks"

    @property
    def mainframe_state(self) -> str:
        return f"{self.base}/mainframe/state"

    @property
    def mainframe_traffic(self) -> str:
        return f"{self.base}/mainframe/traffic"

    @property
    def mainframe_traffic_table(self) -> str:
        return f"{self.base}/mainframe/traffic/table"

    def mainframe_task(self, task_id: str) -> str:
        return f"{self.base}/mainframe/tasks/{check_id(task_id, 'task id')}"

    def mainframe_cancel(self, task_id: str) -> str:
        return f"{self.mainframe_task(task_id)}/cancel"

    # task records and quantum communication
    def task(self, task_id: str) -> str:
        return f"{self.base}/task/{check_id(task_id, 'task id')}"

    def qcomm(self, sender: str, receiver: str, channel: str) -> str:
        return (
            f"{self.base}/qcomm/{check_id(sender, 'sender id')}/"
            f"{check_id(receiver, 'receiver id')}/{_chunk(channel, 'channel')}"
        )

    # wildcards (each stays within one kind of key)
    @property
    def everything(self) -> str:
        return f"{self.base}/**"

    @property
    def all_qubot_tokens(self) -> str:
        return f"{self.base}/qubot/*"

    @property
    def all_liveliness(self) -> str:
        return f"{self.base}/**"

    @property
    def all_states(self) -> str:
        return f"{self.base}/qubot/*/state"

    @property
    def all_events(self) -> str:
        return f"{self.base}/qubot/*/event"

    @property
    def all_bids(self) -> str:
        return f"{self.base}/qubot/*/bid"

    @property
    def all_task_queries(self) -> str:
        return f"{self.base}/mainframe/tasks/*"

    @property
    def all_cancels(self) -> str:
        return f"{self.base}/mainframe/tasks/*/cancel"

    @property
    def all_traffic_directives(self) -> str:
        return f"{self.base}/qubot/*/traffic"

    @property
    def all_tasks(self) -> str:
        return f"{self.base}/task/*"

    def qcomm_into(self, receiver: str, channel: str) -> str:
        """One qcomm channel into ``receiver`` from any sender (a coordinator's reports)."""
        return f"{self.base}/qcomm/*/{check_id(receiver, 'receiver id')}/{_chunk(channel, 'channel')}"

    def qcomm_to(self, receiver: str) -> str:
        return f"{self.base}/qcomm/*/{check_id(receiver, 'receiver id')}/*"

    # benchmarks: the echo queryable, the floor of a query round trip
    @property
    def bench_echo(self) -> str:
        return f"{self.base}/bench/echo"

    # qnet: the simulated quantum physical layer
    @property
    def qnet_token(self) -> str:
        return f"{self.base}/qnet"

    @property
    def qnet_state(self) -> str:
        return f"{self.base}/qnet/state"

    def qnet_ops(self, holder: str) -> str:
        return f"{self.base}/qnet/ops/{check_id(holder, 'holder id')}"

    @property
    def all_qnet_ops(self) -> str:
        return f"{self.base}/qnet/ops/*"

    @property
    def all_quantum_tx(self) -> str:
        """Qubits entering the quantum channel (only qnet subscribes)."""
        return f"{self.base}/qcomm/*/*/{QUANTUM_TX}"


@dataclass(frozen=True)
class ParsedKey:
    """What a concrete key names. `kind` is one of the names in `KIND_MODELS` (contract.codec)."""

    fleet: str
    kind: str
    qubot: str | None = None
    task_id: str | None = None
    sensor: str | None = None
    sender: str | None = None
    receiver: str | None = None
    channel: str | None = None


def parse_key(key: str) -> ParsedKey:
    """Name what a concrete key expression is; `BadKey` for anything outside the contract."""
    parts = str(key).split("/")
    if len(parts) < 3 or parts[0] != ROOT:
        raise BadKey(f"not a qubot-fleet key: {key!r}")
    fleet, rest = check_id(parts[1], "fleet"), parts[2:]
    head, n = rest[0], len(rest)
    if head == "qubot" and n >= 2:
        qubot = check_id(rest[1], "qubot id")
        if n == 2:
            return ParsedKey(fleet, "qubot_token", qubot=qubot)
        if n == 3 and rest[2] in ("state", "event", "bid", "bids", "assign", "traffic"):
            return ParsedKey(fleet, f"qubot_{rest[2]}", qubot=qubot)
        if n == 4 and rest[2] == "sensor":
            return ParsedKey(fleet, "qubot_sensor", qubot=qubot, sensor=_chunk(rest[3], "sensor"))
    elif head == "mainframe":
        if n == 1:
            return ParsedKey(fleet, "mainframe_token")
        if n == 2 and rest[1] in ("submit", "tasks", "state", "traffic"):
            return ParsedKey(fleet, f"mainframe_{rest[1]}")
        if n == 3 and rest[1] == "traffic" and rest[2] == "table":
            return ParsedKey(fleet, "mainframe_traffic_table")
        if n == 3 and rest[1] == "tasks":
            return ParsedKey(fleet, "mainframe_task", task_id=check_id(rest[2], "task id"))
        if n == 4 and rest[1] == "tasks" and rest[3] == "cancel":
            return ParsedKey(fleet, "mainframe_cancel", task_id=check_id(rest[2], "task id"))
    elif head == "qnet":
        if n == 1:
            return ParsedKey(fleet, "qnet_token")
        if n == 2 and rest[1] == "state":
            return ParsedKey(fleet, "qnet_state")
        if n == 3 and rest[1] == "ops":
            return ParsedKey(fleet, "qnet_ops", qubot=check_id(rest[2], "holder id"))
    elif head == "task" and n == 2:
        return ParsedKey(fleet, "task", task_id=check_id(rest[1], "task id"))
    elif head == "qcomm" and n == 4:
        return ParsedKey(
            fleet,
            "qcomm",
            sender=check_id(rest[1], "sender id"),
            receiver=check_id(rest[2], "receiver id"),
            channel=_chunk(rest[3], "channel"),
        )
    raise BadKey(f"key not in the wire contract: {key!r}")
