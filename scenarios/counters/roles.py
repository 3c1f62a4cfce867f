"""Roles of the `counters` scenario: periodic counters and a watcher woken only by a change of a key."""
from __future__ import annotations

from typing import Any

from bus.errors import ScenarioError
from bus.participant import Context, Participant, Snapshot

MODULUS = 1_000_003


def _keys(scenario, spec, name: str) -> tuple[str, ...]:
    value = spec.params.get(name, ())
    if not isinstance(value, tuple) or not all(isinstance(k, str) and k.count("/") == 1 for k in value):
        raise ScenarioError(str(scenario.path), f"roles.{spec.name}.{name}", "must be a list of 'role/entry' keys",
                            f'write {name} = ["alpha/count"]')
    return value


def _magnitude(value: Any) -> int:
    """An integer summary of an entry this scenario's roles write: a count, a wake count, a list length."""
    if isinstance(value, dict):
        return int(value.get("count", value.get("woken", 0)))
    return len(value) if isinstance(value, list) else 0


class Counter(Participant):
    """Each step: count <- (count + sum of the counts it reads + a random integer in [1, 100)) mod 1,000,003.

    params: reads (list of 'role/entry' keys); writes `count` = {"count", "draw", "u"}.
    """

    period = 1
    state_format = "counters.counter/1"  # {"count": int}; also rust:counter's

    @classmethod
    def check(cls, scenario, spec) -> None:
        _keys(scenario, spec, "reads")

    def setup(self, ctx: Context) -> None:
        self.reads = tuple(ctx.params.get("reads", ()))
        self.rng = ctx.rng
        self.count = 0

    def step(self, tick: int, bb: Snapshot) -> dict[str, Any]:
        seen = sum(_magnitude(bb.get(key)) for key in self.reads)
        draw = int(self.rng.integers(1, 100)[0])
        self.count = (self.count + seen + draw) % MODULUS
        return {"count": {"count": self.count, "draw": draw, "u": self.rng.uniform()}}

    def state(self) -> dict[str, Any]:
        return {"count": self.count}

    def restore(self, state: dict[str, Any]) -> None:
        self.count = state["count"]


class Watcher(Participant):
    """Runs only when one of `wakes_on` changed; writes `seen` = how often it woke and what it saw.

    params: wakes_on (list of keys, also read).
    """

    period = None
    state_format = "counters.watcher/1"  # {"woken": int}; also rust:watcher's

    @classmethod
    def check(cls, scenario, spec) -> None:
        if not _keys(scenario, spec, "wakes_on"):
            raise ScenarioError(str(scenario.path), f"roles.{spec.name}.wakes_on", "is empty",
                                "name at least one key whose change wakes the watcher")

    def setup(self, ctx: Context) -> None:
        self.wakes_on = tuple(ctx.params["wakes_on"])
        self.reads = self.wakes_on
        self.rng = ctx.rng
        self.woken = 0

    def step(self, tick: int, bb: Snapshot) -> dict[str, Any]:
        self.woken += 1
        changed = [key for key in self.reads if bb.changed(key)]
        return {"seen": {"woken": self.woken, "changed": changed, "noise": self.rng.normal(0.0, 1.0)}}

    def state(self) -> dict[str, Any]:
        return {"woken": self.woken}

    def restore(self, state: dict[str, Any]) -> None:
        self.woken = state["woken"]


class SkewedCounter(Counter):
    """Another implementation of a counter, for hot-swap examples: each step adds one more."""

    def step(self, tick: int, bb: Snapshot) -> dict[str, Any]:
        outputs = super().step(tick, bb)
        self.count = (self.count + 1) % MODULUS
        outputs["count"]["count"] = self.count
        return outputs
