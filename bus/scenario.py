"""The run description the runtime needs: frozen dataclasses of a loaded scenario (the run, its roles, its
scheduled events, its sections) and how a role's `module:Class` becomes its class. `scenarios.loader`
reads and validates scenario files into these."""
from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping

from bus.errors import ScenarioError
from bus.foreign import is_rust, rust_role_class
from bus.participant import Participant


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


def import_impl(impl: str, file: str, field: str) -> type[Participant]:
    """'module:Class' -> the Participant subclass, or a ScenarioError naming the field ('rust:<name>': RustRole)."""
    if is_rust(impl):
        return rust_role_class(impl, file, field)
    module_name, sep, class_name = impl.partition(":")
    if not sep or not module_name or not class_name:
        raise ScenarioError(file, field, f"{impl!r} is not of the form 'module:Class'",
                            "write e.g. impl = \"world.participant:World\"")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ScenarioError(file, field, f"module {module_name!r} cannot be imported ({exc})",
                            "check the module path") from exc
    cls = getattr(module, class_name, None)
    if not (isinstance(cls, type) and issubclass(cls, Participant)):
        raise ScenarioError(file, field, f"{impl!r} is not a Participant subclass",
                            "name a class that derives from bus.participant.Participant")
    return cls
