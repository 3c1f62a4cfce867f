"""Frozen dataclasses of a loaded scenario: the run, its roles, its scheduled events, its sections."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping


@dataclass(frozen=True)
class RoleSpec:
    """One role of the run: its name, implementation `module:Class`, period override and own params."""

    name: str
    impl: str
    params: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))
    period: int | None = None            # None = the class's own period
    period_given: bool = False           # True when the scenario set `period` (even to 0 = woken only)


@dataclass(frozen=True)
class Event:
    """A scheduled scenario event: at `tick`, the director publishes `action` with its fields."""

    tick: int
    action: str
    fields: Mapping[str, Any]


@dataclass(frozen=True)
class Scenario:
    """A validated scenario file.

    path: the TOML file; name, seed, dt_s (seconds per tick), ticks (run length); roles in file
    order; events sorted by tick; sections: every other top-level table (world, robot, sensors,
    maps, ...) as read-only mappings, validated by the role implementations that use them.
    """

    path: Path
    name: str
    seed: int
    dt_s: float
    ticks: int
    roles: tuple[RoleSpec, ...]
    events: tuple[Event, ...]
    sections: Mapping[str, Any]
    description: str = ""

    @property
    def directory(self) -> Path:
        return self.path.parent

    def role(self, name: str) -> RoleSpec:
        for spec in self.roles:
            if spec.name == name:
                return spec
        raise KeyError(name)

    @property
    def role_names(self) -> tuple[str, ...]:
        return tuple(spec.name for spec in self.roles)

    def resolve(self, relative: str) -> Path:
        """A path written in the scenario, relative to the scenario file's folder."""
        return (self.directory / relative).resolve()

    def section(self, name: str) -> Mapping[str, Any]:
        """A top-level table, empty when absent."""
        return self.sections.get(name, MappingProxyType({}))

    def with_overrides(self, seed: int | None = None, ticks: int | None = None) -> "Scenario":
        from dataclasses import replace
        return replace(self, seed=self.seed if seed is None else seed, ticks=self.ticks if ticks is None else ticks)
