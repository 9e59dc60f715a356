"""The mainframe's options as one model that checks its own ranges.

Why a model: a mainframe started by `qubot-fleet mainframe`, by `python -m
qubot_fleet.nodes.mainframe`, by a launch or by a program of its own is refused for
the same reasons in the same words; the flags map onto its fields (`process.py`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, field_validator

from qubot_fleet.contract.keys import check_id
from qubot_fleet.dispatch.config import DispatcherConfig
from qubot_fleet.nodes.live_access import LiveAccess

MIN_SPLIT_SIZE = 4096  # a split below one MCAP chunk's worth makes files of headers only


class MainframeOptions(BaseModel):
    """Everything the mainframe takes besides the mesh flags."""

    model_config = ConfigDict(frozen=True, arbitrary_types_allowed=True, extra="forbid")

    fleet: str = "default"
    db: str = "fleet.db"
    record: str | None = None
    world: Any = None  # a world.grid.World, drawn by the recorder and the traffic schedule's floor
    split_size: int | None = Field(None, ge=MIN_SPLIT_SIZE)
    split_duration: float | None = Field(None, gt=0)
    overwrite: bool = False  # replace an existing --record file (else the next free FILE.N.mcap)
    foxglove: tuple[str, int] | None = None  # serve the live view here (host, port)
    live: LiveAccess = Field(default_factory=LiveAccess)  # what the live view exposes (nodes/live_access.py)
    dispatch: DispatcherConfig = Field(default_factory=DispatcherConfig)  # checks its own ranges
    assign_timeout_s: float = Field(1.0, gt=0, le=60)
    state_period_s: float = Field(1.0, gt=0)
    reply_timeout_s: float = Field(5.0, gt=0)
    ros2: Any = None  # a ros2.graph.Ros2Options: also publish the map and the fleet to ROS 2 (nodes.ros2_bridge)

    @field_validator("fleet")
    @classmethod
    def _fleet(cls, value: str) -> str:
        return check_id(value, "fleet")

    @field_validator("db")
    @classmethod
    def _db(cls, value: str) -> str:
        folder = Path(value).parent
        if not folder.is_dir():
            raise ValueError(f"the ledger's folder {folder} does not exist")
        return str(Path(value))

    @field_validator("record")
    @classmethod
    def _record(cls, value: str | None) -> str | None:
        if value is not None and not Path(value).resolve().parent.is_dir():
            raise ValueError(f"the recording's folder {Path(value).resolve().parent} does not exist")
        return value
