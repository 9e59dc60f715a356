"""The traffic protocol's values to and from the wire, field by field.

Why a module of its own: the qubot sends what the mainframe reads and the mainframe
answers what the qubot reads; both sides translate with these four functions, so the
pure values (traffic.protocol) and the contract (contract.traffic) meet in one place.
"""

from __future__ import annotations

from qubot_fleet.contract import traffic as t
from qubot_fleet.traffic.protocol import Answer, Ask, Member, Problem, Proposal, Report

__all__ = ["answer_from_wire", "answer_to_wire", "ask_from_wire", "ask_to_wire"]


def _cells(cells: object) -> tuple[tuple[int, int], ...]:
    return tuple((int(c[0]), int(c[1])) for c in cells)  # type: ignore[attr-defined]


def _cell(cell: object) -> tuple[int, int] | None:
    return None if cell is None else (int(cell[0]), int(cell[1]))  # type: ignore[index]


def ask_to_wire(ask: Ask) -> t.TrafficRequest:
    rep, p = ask.report, ask.proposal
    return t.TrafficRequest(
        qubot=rep.qubot,
        boot_ns=rep.boot_ns,
        report=rep.report,
        cell=rep.cell,
        granted=list(rep.granted),
        want=list(ask.want),
        goal=rep.goal,
        moving=rep.moving,
        proposal=None
        if p is None
        else t.JointMove(
            group=p.group,
            cells=list(p.cells),
            method="grover" if p.method == "grover" else "classical",
            oracle_queries=p.oracle_queries,
            classical_queries=p.classical_queries,
        ),
    )


def ask_from_wire(req: t.TrafficRequest, status: str = "busy") -> Ask:
    p = req.proposal
    report = Report(
        req.qubot,
        req.boot_ns,
        req.report,
        _cell(req.cell) or (0, 0),
        _cells(req.granted),
        status,
        _cell(req.goal),
        req.moving,
    )
    proposal = (
        None if p is None else Proposal(p.group, _cells(p.cells), p.method, p.oracle_queries, p.classical_queries)
    )
    return Ask(report, _cells(req.want), proposal)


def answer_to_wire(a: Answer) -> t.TrafficReply:
    lead = a.lead
    return t.TrafficReply(
        qubot=a.qubot,
        report=a.report,
        ready=a.ready,
        granted=list(a.granted),
        blocked=a.blocked,
        blocked_by=a.blocked_by,
        blocker=a.blocker,
        static=list(a.static)[: t.MAX_STATIC],
        directive=a.directive,
        lead=None
        if lead is None
        else t.JointProblem(
            group=lead.group,
            members=[t.JointMember(qubot=m.qubot, cell=m.cell, goal=m.goal) for m in lead.members],
            occupied=list(lead.occupied)[: t.MAX_STATIC],
            deadlocked=lead.deadlocked,
        ),
        refused=a.refused,
    )


def answer_from_wire(r: t.TrafficReply) -> Answer:
    lead = r.lead
    return Answer(
        r.qubot,
        r.report,
        ready=r.ready,
        granted=_cells(r.granted),
        blocked=_cell(r.blocked),
        blocked_by=r.blocked_by,
        blocker=r.blocker,
        static=_cells(r.static),
        directive=_cell(r.directive),
        lead=None
        if lead is None
        else Problem(
            lead.group,
            tuple(Member(m.qubot, _cell(m.cell) or (0, 0), _cell(m.goal)) for m in lead.members),
            _cells(lead.occupied),
            lead.deadlocked,
        ),
        refused=r.refused,
    )
