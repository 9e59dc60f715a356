"""The traffic table as people read it (`traffic show`, and `status` beside the tasks)."""

from __future__ import annotations

from qubot_fleet.cli import ui
from qubot_fleet.contract.traffic import TrafficTable

__all__ = ["print_table"]


def _cell(cell: object) -> str:
    return "-" if cell is None else f"{cell[0]},{cell[1]}"  # type: ignore[index]


def print_table(table: TrafficTable) -> None:
    rows = [
        (
            h.qubot,
            _cell(h.cell),
            " ".join(_cell(c) for c in h.granted) or "-",
            h.status + ("" if h.confirmed else " (from ledger)"),
            f"{h.waiting_for} for {_cell(h.wait_cell)}" if h.waiting_for else "-",
            _cell(h.directive),
            h.world,
        )
        for h in table.holders
    ]
    ui.table(["qubot", "cell", "granted", "status", "waits", "directive", "map"], rows)
    counts = table.counts
    if counts:
        keys = ("asks", "granted", "denied", "deadlocks", "yields", "directives", "ungranted-moves")
        ui.line(", ".join(f"{k} {counts.get(k, 0)}" for k in keys))
