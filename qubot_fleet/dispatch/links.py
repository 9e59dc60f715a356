"""Tokens that go together are a broken link, not dead qubots.

A qubot's liveliness token going says "lost" only when the mainframe's own link is up
and the token went alone. So a token that goes is judged `settle_s` later: back by then,
it was a blip (nothing happens); gone with others (all the alive ones, two at least), or
while this session has no router, it is the link, and their attempts are held instead
of requeued (the dispatcher's `hold_s` rule). Time is passed in: no clock here.
"""

from __future__ import annotations

from qubot_fleet.dispatch.config import NS


class Links:
    def __init__(self, settle_s: float) -> None:
        self.settle_ns = int(settle_s * NS)
        self._vanishing: dict[str, int] = {}  # qubot -> when its token went, not judged yet
        self._had_router = False
        self._router = True

    def router(self, present: bool) -> None:
        """Whether this session has a router now (the node looks)."""
        self._had_router = self._had_router or present
        self._router = present

    @property
    def down(self) -> bool:
        """This session had a router and has none now."""
        return self._had_router and not self._router

    @property
    def waiting(self) -> bool:
        """Tokens gone and not judged yet."""
        return bool(self._vanishing)

    def gone(self, qubot: str, now: int) -> None:
        self._vanishing.setdefault(qubot, now)

    def back(self, qubot: str) -> bool:
        """The token is back: True if it had gone and was not judged yet (a blip)."""
        return self._vanishing.pop(qubot, None) is not None

    def judge(self, now: int, alive: int) -> tuple[list[str], bool]:
        """Once the first token gone has stayed gone `settle_s`: every qubot gone so far
        (in id order), and whether it was the link; nothing before then."""
        if not self._vanishing or now - min(self._vanishing.values()) < self.settle_ns:
            return [], False
        gone, self._vanishing = sorted(self._vanishing), {}
        return gone, self.down or (len(gone) >= 2 and len(gone) >= alive)
