"""A qubot's options as one model that checks its own ranges.

Why a model and not checks beside the flags: a qubot started by `qubot-fleet qubot`,
by `python -m qubot_fleet.nodes.qubot`, by a launch's zygote or by a test is refused
for the same reasons in the same words; the flags map onto its fields (`nodes/qubot.py`).
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from qubot_fleet.contract.keys import check_id
from qubot_fleet.quantum.noise import NOISELESS, NoiseModel, parse_noise
from qubot_fleet.quantum.qiskit_backend import qiskit_available
from qubot_fleet.robot.decision import BACKENDS
from qubot_fleet.world.grid import Cell


class QubotConfig(BaseModel):
    model_config = ConfigDict(frozen=True, arbitrary_types_allowed=True, extra="forbid")

    qubot_id: str
    fleet: str = "default"
    world: str = "rooms_with_corridor"
    start: Cell | None = None
    rate_hz: float = Field(10.0, ge=0.1, le=1000.0)  # ticks (moves and state messages) per second
    seed: int = Field(0, ge=0)
    anomalies: int = Field(0, ge=0)
    site_seed: int = 0  # the site's field is the same for every qubot on it, whatever its own seed
    depolarizing: float = Field(0.0, ge=0.0, le=1.0)  # Werner p of the bus's Bell pairs
    noise: NoiseModel = NOISELESS  # per-QCU noise (quantum.noise); the bus's pairs keep `depolarizing`
    backend: str = "numpy"  # where decision rounds run (robot.decision.BACKENDS)
    qkd_secret: str | None = None  # the deployment's pre-shared QKD secrets (nodes.qkd_files)
    traffic: bool = True  # every step granted by the mainframe's traffic schedule (docs/traffic.md)
    position_file: str | None = None  # where the qubot keeps its cell, to resume there after a restart
    ros2: Any = None  # a ros2.graph.Ros2Options: also publish to ROS 2 (nodes.ros2_bridge); None: off

    @field_validator("qubot_id")
    @classmethod
    def _qubot_id(cls, value: str) -> str:
        return check_id(value, "qubot id")

    @field_validator("fleet")
    @classmethod
    def _fleet(cls, value: str) -> str:
        return check_id(value, "fleet")

    @field_validator("noise", mode="before")
    @classmethod
    def _noise(cls, value: object) -> object:
        """A spec such as `depolarizing=0.01,t1=50e-6` is read by quantum.noise's parser."""
        return parse_noise(value) if isinstance(value, str) else value

    @field_validator("backend")
    @classmethod
    def _backend(cls, value: str) -> str:
        if value not in BACKENDS:
            raise ValueError(f"must be one of {', '.join(BACKENDS)}")
        return value

    @model_validator(mode="after")
    def _backend_present(self) -> QubotConfig:
        if self.backend == "qiskit" and (reason := qiskit_available()) is not None:
            raise ValueError(f"--backend qiskit: {reason}")
        return self
