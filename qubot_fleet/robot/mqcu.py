"""The MQCU and the robot body: the paper's Fig. 1 wired together.

    information acquisition      MQCU (QCUs + quantum bus)          controller/actuator
    SquidSensor, Hall sensor -> sensing QCU --bus--> communication    decision QCU --CNOTs-->
                                memory QCU  --bus--> decision QCU      actuator -> World.step

``MQCU`` owns four QCUs, each with its own register sized for its job, and the
QuantumBus between them.  ``Qubot`` is one robot: a world and its magnetic field, a
cell, the MQCU, the controller and actuator, the two sensors, and what it has learned.
It never touches the network; a node drives it (see robot.runtime).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from qubot_fleet.learning.base import DEFAULT_HYPER
from qubot_fleet.quantum.noise import NOISELESS, NoiseModel
from qubot_fleet.robot.bus import QuantumBus, Transfer
from qubot_fleet.robot.controller import Actuator, Move, QuantumController
from qubot_fleet.robot.decision import Decision, DecisionQCU, RoundBackend
from qubot_fleet.robot.qcu import QCU, MemoryQCU
from qubot_fleet.robot.qnd import ANCILLA, SensingQCU
from qubot_fleet.robot.sensors import QuantumWellHallSensor, SensorSample, SquidSensor
from qubot_fleet.robot.traffic import TrafficClient
from qubot_fleet.world.field import MagneticField
from qubot_fleet.world.grid import ACTIONS, Cell, World, as_cell
from qubot_fleet.world.rewards import DEFAULT_REWARDS, Rewards

__all__ = ["MQCU", "LearnedPolicy", "Qubot", "planted_field"]


class MQCU:
    """Multi quantum computing units: decision, memory, sensing, communication + bus."""

    def __init__(
        self,
        n_states: int,
        rng: np.random.Generator,
        n_actions: int = len(ACTIONS),
        depolarizing: float = 0.0,
        noise: NoiseModel = NOISELESS,
        decision_budget: int | None = None,
        backend: RoundBackend | None = None,
    ) -> None:
        streams = rng.spawn(5)
        self.decision = DecisionQCU(n_actions, streams[0], noise=noise, max_queries=decision_budget, backend=backend)
        self.memory = MemoryQCU("memory", n_states, self.decision.n_qubits, streams[1], noise=noise)
        self.sensing = SensingQCU(streams[2])
        self.communication = QCU("communication", "communication", 2, streams[3])
        self.bus = QuantumBus(streams[4], depolarizing=depolarizing)

    @property
    def qcus(self) -> dict[str, object]:
        return {
            "decision": self.decision,
            "memory": self.memory,
            "sensing": self.sensing,
            "communication": self.communication,
        }

    def recall_policy(self, state: int) -> Transfer:
        """Prepare the stored register of ``state`` and move it into the decision QCU (bus)."""
        mem = self.memory.prepare(state)
        qs = list(range(self.decision.n_qubits))
        self.decision.reset()
        _, new_dec, report = self.bus.teleport(mem, qs, self.decision.register, qs)
        self.decision.register = new_dec
        return report

    def report_flag(self, flag: bool) -> tuple[int, Transfer]:
        """Sensing QCU: encode a detection in the probe, QND-read it (majority of 3), and
        send a copy on: the ancilla, CNOT'd from the probe, is teleported to the
        communication QCU; the probe keeps the verdict, and reads the same again later."""
        self.sensing.encode(flag)
        bit = self.sensing.majority_readout(3)  # repeated QND readouts beat readout error
        self.sensing.copy_to_ancilla()
        self.communication.reset()
        new_s, new_c, report = self.bus.teleport(self.sensing.register, [ANCILLA], self.communication.register, [0])
        self.sensing.register, self.communication.register = new_s, new_c
        return bit, report

    def stats(self) -> dict[str, object]:
        return {
            **self.decision.stats(),
            "qnd_readouts": self.sensing.readouts,
            "bus": self.bus.stats(),
        }


@dataclass
class LearnedPolicy:
    """What a ``learn`` task leaves behind for later navigation."""

    algorithm: str
    goal: Cell
    values: np.ndarray  # (rows, cols)
    table: np.ndarray  # (rows, cols, A)
    amplitudes: np.ndarray | None  # (rows, cols, A) for the QRL rules
    gamma: float = DEFAULT_HYPER["qrl"]["gamma"]


def planted_field(world: World, anomalies: int, seed: int) -> MagneticField:
    """The default background plus ``anomalies`` seeded dipoles (none: a clean site)."""
    if anomalies == 0:
        return MagneticField()
    return MagneticField.planted(world, np.random.default_rng([int(seed), 0x5EED]), count=int(anomalies))


@dataclass
class Qubot:
    """One quantum robot in a world; every random draw comes from ``seed``."""

    world: World
    cell: Cell
    seed: int = 0
    field: MagneticField = field(default_factory=MagneticField)
    depolarizing: float = 0.0
    rewards: Rewards = DEFAULT_REWARDS
    noise: NoiseModel = NOISELESS
    decision_budget: int | None = None  # Durr-Hoyer queries per decision (None: its full budget)
    backend: RoundBackend | None = None  # None: rounds run on the decision QCU's own register
    traffic: TrafficClient | None = None  # on a shared floor: every step is granted first (robot.traffic)

    def __post_init__(self) -> None:
        self.cell = (int(self.cell[0]), int(self.cell[1]))
        if not self.world.is_free(self.cell):
            raise ValueError(f"start cell {self.cell} is blocked or off the {self.world.rows}x{self.world.cols} grid")
        root = np.random.default_rng(self.seed)
        streams = root.spawn(5)
        self.mqcu = MQCU(
            self.world.n_states,
            streams[0],
            depolarizing=self.depolarizing,
            noise=self.noise,
            decision_budget=self.decision_budget,
            backend=self.backend,
        )
        self.actuator = Actuator(self.mqcu.decision.n_qubits, streams[1])
        self.controller = QuantumController(self.mqcu.decision, self.actuator)
        self.sensors: dict[str, SquidSensor | QuantumWellHallSensor] = {
            "squid": SquidSensor(streams[2]),
            "hall": QuantumWellHallSensor(streams[3]),
        }
        self.task_rng = streams[4]
        self.on_move: Callable[[Cell], None] | None = None  # the node stamps and publishes each move
        self.learned: dict[Cell, LearnedPolicy] = {}

    # -- acting -------------------------------------------------------------------
    def action_costs(self, cost_to_go: np.ndarray, cell: Cell | None = None) -> np.ndarray:
        """One step plus the cost-to-go of the cell each action leads to."""
        cell = self.cell if cell is None else cell
        return np.array([1.0 + float(cost_to_go[self.world.step(cell, a)]) for a in range(len(ACTIONS))])

    def plan_step(self, costs: np.ndarray, goal: Cell | None = None) -> tuple[Move, Decision]:
        """Durr-Hoyer over ``costs`` on the decision register (the actuator reads every
        round), then the actuator executes the reading that improved last, if the
        traffic schedule grants the cell it leads to (else the qubot waits where it is)."""
        decision = self.mqcu.decision.decide(costs, self.controller)
        move = self.actuator.execute(self.world, self.cell, decision.action)
        if move.moved and not self.enter(move.after, goal):
            move = Move(move.action, move.command, move.before, move.before, False)
        return move, decision

    def enter(self, target: Cell, goal: Cell | None = None) -> bool:
        """Stand on `target` (a neighbour) if traffic allows: asked for, granted, entered."""
        if target == self.cell:
            return True
        if self.traffic is not None and not self.traffic.may_enter(self.cell, target, goal):
            return False
        self.cell = target
        if self.traffic is not None:
            self.traffic.entered(target)
        if self.on_move is not None:
            self.on_move(target)
        return True

    def policy_step(self, state_cell: Cell | None = None) -> tuple[Move, Transfer]:
        """Act from the stored QRL register: bus it to the decision QCU, let it collapse."""
        cell = self.cell if state_cell is None else state_cell
        transfer = self.mqcu.recall_policy(self.world.index(cell))
        move = self.controller.act(self.world, cell)
        return move, transfer

    def read(self, sensor: str) -> SensorSample:
        if sensor not in self.sensors:
            raise ValueError(f"unknown sensor {sensor!r}; this qubot has {sorted(self.sensors)}")
        return self.sensors[sensor].read(self.field, self.cell)

    # -- learned values -------------------------------------------------------------
    def remember(self, policy: LearnedPolicy) -> None:
        """Keep a learn task's values (navigate uses them) and its amplitudes (memory QCU)."""
        self.learned[policy.goal] = policy
        if policy.amplitudes is not None:
            self.store_amplitudes(policy.amplitudes)

    def store_amplitudes(self, amplitudes: np.ndarray) -> None:
        self.mqcu.memory.store(np.asarray(amplitudes).reshape(self.world.n_states, -1))

    def learned_costs(self, goal: Cell) -> np.ndarray | None:
        """Per-cell cost-to-go from learned values, if they lead from here to ``goal``.

        cost-to-go(s') = -(reward + gamma V(s')) minus the step already counted, so
        action_costs picks the action with the best one-step Bellman lookahead.  The
        values are checked by one classical greedy rollout first: values that loop
        (not yet converged) are not used.
        """
        goal = as_cell(goal, "goal")
        pol = self.learned.get(goal)
        if pol is None:
            return None
        ctg = -(pol.gamma * pol.values)
        ctg[goal] = -self.rewards.goal - 1.0  # entering the goal: r = +goal, terminal
        ctg = np.where(self.world.blocked, np.inf, ctg)
        cell, seen = self.cell, {self.cell}
        while cell != goal:
            costs = self.action_costs(ctg, cell)
            cell = self.world.step(cell, int(np.argmin(costs)))
            if cell in seen:
                return None
            seen.add(cell)
        return ctg
