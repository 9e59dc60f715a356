"""What a shaped link adds (`Shaping`: delay, jitter, the TCP-loss model) and when each
segment may leave (`LinkModel`): pure, no clock or sockets, no asyncio.

Why apart from the relay (`bench.faultlab.shaper`): the figures and their flags have one owner, used
by the shaper's own command and by `bench mesh`, whose CLI must not import asyncio to
build its flags; the model is tested without a socket. Why the loss is only a model:
`bench.faultlab.shaper`'s docstring.
"""

from __future__ import annotations

import argparse
import random
from dataclasses import dataclass, field

MSS = 1448  # bytes per segment: a 1500-byte MTU less IP and TCP headers with timestamps
TCP_RTO_MIN_MS = 200.0  # Linux's minimum retransmission timeout


@dataclass(frozen=True)
class Shaping:
    """What a shaped link adds, per direction (one owner of these figures and their flags)."""

    delay_ms: float = 0.0
    jitter_ms: float = 0.0
    hold: float = 0.0  # fraction of segments held one RTO (the model of TCP loss); 0 = none
    rto_ms: float | None = None  # None: TCP_RTO_MIN_MS + the round trip (2 x delay)

    def __post_init__(self) -> None:
        if self.delay_ms < 0 or self.jitter_ms < 0 or not 0 <= self.hold < 1 or (self.rto_ms or 0) < 0:
            raise ValueError("delay, jitter and RTO must be >= 0 and the held fraction in [0, 1)")

    @property
    def rto(self) -> float:
        """Seconds a held segment waits on top of its delay."""
        return (self.rto_ms if self.rto_ms is not None else TCP_RTO_MIN_MS + 2 * self.delay_ms) / 1e3

    def label(self) -> str:
        out = f"shaped {self.delay_ms:g} ms" + (f" +- {self.jitter_ms:g}" if self.jitter_ms else "")
        if self.hold:
            out += f", {100 * self.hold:g}% held {1e3 * self.rto:.0f} ms (TCP-loss model)"
        return out + " each way"

    def args(self) -> list[str]:
        """The flags (`add_arguments`) that give this shaping to `python -m qubot_fleet.bench.faultlab.shaper`."""
        out = ["--delay-ms", f"{self.delay_ms:g}", "--jitter-ms", f"{self.jitter_ms:g}"]
        out += ["--loss-model", f"{100 * self.hold:g}"]
        return out + (["--rto-ms", f"{self.rto_ms:g}"] if self.rto_ms is not None else [])

    @staticmethod
    def add_arguments(parser: argparse.ArgumentParser, delay_default: float | None = 0.0) -> None:
        """The shaping flags, for the shaper's own command and for `bench mesh` (one owner)."""
        add = parser.add_argument
        add("--delay-ms", type=float, default=delay_default, help="one-way delay added to each direction, ms")
        add(
            "--jitter-ms",
            type=float,
            default=0.0,
            help="+- uniform jitter on each segment's delay, ms (never reorders)",
        )
        add(
            "--loss-model",
            type=float,
            default=0.0,
            metavar="PCT",
            help="PCT%% of TCP segments held one RTO (what TCP makes of loss; not packet loss)",
        )
        add("--rto-ms", type=float, default=None, help="the hold of --loss-model (default: 200 + 2 x delay)")

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> Shaping:
        """From `add_arguments`' flags; ValueError (one line) when out of range."""
        return cls(args.delay_ms or 0.0, args.jitter_ms, args.loss_model / 100, args.rto_ms)


@dataclass
class LinkModel:
    """One direction of a link: when each segment of what was read at `now` may leave."""

    shaping: Shaping
    seed: int = 0
    held: int = 0
    segments: int = 0
    _last: float = float("-inf")
    _rng: random.Random = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._rng = random.Random(self.seed)

    def schedule(self, now: float, nbytes: int) -> list[tuple[float, int]]:
        """(release time, end offset) per segment of `nbytes` read at `now`; times never decrease."""
        s, out = self.shaping, []
        for end in range(MSS, nbytes + MSS, MSS):
            t = now + max(0.0, s.delay_ms / 1e3 + self._rng.uniform(-s.jitter_ms, s.jitter_ms) / 1e3)
            if s.hold and self._rng.random() < s.hold:
                t += s.rto
                self.held += 1
            self._last = max(self._last, t)
            self.segments += 1
            out.append((self._last, min(end, nbytes)))
        return out
