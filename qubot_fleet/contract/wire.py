"""Every message type of the wire contract, in one tuple: what the schemas export, the
recording embeds, and the wire tests walk."""

from __future__ import annotations

from qubot_fleet.contract import messages as m
from qubot_fleet.contract import qnet as qm
from qubot_fleet.contract import traffic as t

__all__ = ["WIRE_MODELS"]

WIRE_MODELS: tuple[type[m.Message], ...] = (
    m.TaskRequest,
    m.TaskRecord,
    m.TaskList,
    m.TaskEvent,
    m.QubotState,
    m.SensorReading,
    m.Bid,
    m.BidRequest,
    m.Bids,
    m.Assignment,
    m.Ack,
    m.ErrorReply,
    m.LivelinessChange,
    m.MainframeState,
    m.QcommMessage,
    qm.QnetRequest,
    qm.QnetReply,
    qm.QnetState,
    t.TrafficRequest,
    t.TrafficReply,
    t.TrafficDirective,
    t.TrafficTable,
)
