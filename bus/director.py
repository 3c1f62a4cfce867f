"""The `director` role: publishes the scenario's scheduled events at their ticks as `director/events`."""
from __future__ import annotations

from typing import Any

from bus.participant import Context, Participant


def _plain(value: Any) -> Any:
    """Read-only scenario mappings and tuples -> dicts and lists that travel on the blackboard."""
    if hasattr(value, "items"):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


class Director(Participant):
    """Due exactly at the ticks of the scenario's `[[events]]` and at the ticks the conductor hands it the
    operator's events (`simrob goal`, `simrob edit`); writes `events` = [{action, ...fields}], the
    scheduled ones first."""

    role = "director"
    period = None

    def setup(self, ctx: Context) -> None:
        self.by_tick: dict[int, list[dict[str, Any]]] = {}
        for event in ctx.scenario.events:
            self.by_tick.setdefault(event.tick, []).append({"action": event.action, **_plain(event.fields)})
        self.ticks = sorted(self.by_tick)

    def first_tick(self) -> int | None:
        return self.ticks[0] if self.ticks else None

    def next_tick(self, tick: int) -> int | None:
        later = [t for t in self.ticks if t > tick]
        return later[0] if later else None

    def step(self, tick: int, bb) -> dict[str, Any]:
        return {"events": self.by_tick.get(tick, []) + [_plain(event) for event in bb.injected]}
