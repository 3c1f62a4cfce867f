"""Step a World by hand, without a bus: for tests, benchmarks and notebooks.

The harness plays the blackboard: commands and director events given to `step` are stamped as
written in the previous tick, exactly as the runtime would show them (Jacobi semantics).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

from bus.participant import Context, Entry, Snapshot
from bus.r250 import stream_for
from scenarios.loader import load_scenario
from scenarios.model import Scenario
from world.participant import World


class WorldHarness:
    """A set-up World of a scenario (name, path or Scenario) and the blackboard entries it reads."""

    def __init__(self, scenario: str | Path | Scenario, seed: int | None = None):
        self.scenario = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
        seed = self.scenario.seed if seed is None else seed
        spec = self.scenario.role("world")
        self.world = World()
        self.ctx = Context("world", self.scenario, spec.params, stream_for(seed, "world"), self.scenario.dt_s, seed)
        self.world.setup(self.ctx)
        self.tick = 0
        self.entries: dict[str, Entry] = {}
        self._seq = 0

    def _write(self, key: str, value: Any) -> None:
        self._seq += 1
        self.entries[key] = Entry(value, self.tick - 1, self._seq)

    def step(self, command: dict | None = None, events: list[dict] | None = None) -> dict[str, Any]:
        """One world tick; `command`/`events` are seen as written by vital/director in the tick before."""
        if command is not None:
            self._write("vital/command", command)
        if events is not None:
            self._write("director/events", events)
        bb = Snapshot("world", self.tick, frozenset(World.reads), dict(self.entries))
        out = self.world.step(self.tick, bb)
        self.tick += 1
        return out
