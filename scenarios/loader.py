"""Find, parse and validate scenario TOML files into `Scenario` objects."""
from __future__ import annotations

import math
import tomllib
from pathlib import Path
from types import MappingProxyType
from typing import Any, Collection

from bus.errors import ScenarioError
from bus.keys import valid_name
from bus.participant import Participant
from bus.scenario import Event, RoleSpec, Scenario, import_impl

SCENARIOS_DIR = Path(__file__).resolve().parent
_RUN_FIELDS = {"name": str, "seed": int, "dt_s": float, "ticks": int, "description": str}
_ROLE_RESERVED = {"impl", "period"}
DIRECTOR_IMPL = "bus.director:Director"  # added when a scenario has [[events]] or a role reads director/events


def _freeze(value: Any) -> Any:
    if isinstance(value, dict):
        return MappingProxyType({k: _freeze(v) for k, v in value.items()})
    if isinstance(value, list):
        return tuple(_freeze(v) for v in value)
    return value


def scenario_path(name_or_path: str | Path) -> Path:
    """A shipped scenario's name (`counters`) or a path to a TOML file -> the file's path."""
    candidate = Path(name_or_path)
    if candidate.suffix == ".toml" or candidate.exists():
        if not candidate.is_file():
            raise ScenarioError(str(candidate), "scenario", "no such file",
                                "give a path to a scenario TOML file or a name from `simrob scenarios`")
        return candidate.resolve()
    shipped = SCENARIOS_DIR / str(name_or_path) / "scenario.toml"
    if shipped.is_file():
        return shipped
    known = ", ".join(list_scenarios()) or "none"
    raise ScenarioError(str(name_or_path), "scenario", "unknown scenario name",
                        f"use one of: {known}, or a path to a .toml file")


def list_scenarios() -> list[str]:
    """Names of the scenarios shipped in this package."""
    return sorted(p.parent.name for p in SCENARIOS_DIR.glob("*/scenario.toml"))


def _typed(file: str, field: str, value: Any, kind: type) -> Any:
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if not isinstance(value, kind) or isinstance(value, bool) and kind is not bool:
        raise ScenarioError(file, field, f"expected a {kind.__name__}, got {value!r}", f"write a {kind.__name__}")
    return value


def _parse_run(file: str, table: Any) -> dict[str, Any]:
    if not isinstance(table, dict):
        raise ScenarioError(file, "run", "missing [run] table", "add [run] with name, seed, dt_s, ticks")
    unknown = set(table) - set(_RUN_FIELDS)
    if unknown:
        raise ScenarioError(file, f"run.{sorted(unknown)[0]}", "unknown field",
                            f"the [run] fields are {', '.join(_RUN_FIELDS)}")
    run: dict[str, Any] = {}
    for name, kind in _RUN_FIELDS.items():
        if name not in table:
            if name == "description":
                run[name] = ""
                continue
            raise ScenarioError(file, f"run.{name}", "missing", f"add {name} to [run]")
        run[name] = _typed(file, f"run.{name}", table[name], kind)
    if not (math.isfinite(run["dt_s"]) and run["dt_s"] > 0):
        raise ScenarioError(file, "run.dt_s", f"{run['dt_s']} is not a positive number of seconds",
                            "use e.g. dt_s = 0.05 (the thesis's 50 ms sensor cycle)")
    if run["ticks"] < 1:
        raise ScenarioError(file, "run.ticks", "must be at least 1", "give the run length in ticks")
    if not 0 <= run["seed"] < 2**63:
        raise ScenarioError(file, "run.seed", "must be in [0, 2**63)", "use a non-negative integer")
    return run


def _parse_roles(file: str, table: Any) -> list[tuple[RoleSpec, type[Participant]]]:
    if not isinstance(table, dict) or not table:
        raise ScenarioError(file, "roles", "no roles", "add at least one [roles.<name>] table with impl")
    roles = []
    for name, body in table.items():
        field = f"roles.{name}"
        if not valid_name(name):
            raise ScenarioError(file, field, "role names are lower case letters, digits and '_'", "rename the role")
        if not isinstance(body, dict) or "impl" not in body:
            raise ScenarioError(file, f"{field}.impl", "missing", "add impl = \"module:Class\"")
        impl = _typed(file, f"{field}.impl", body["impl"], str)
        cls = import_impl(impl, file, f"{field}.impl")
        period, given = None, "period" in body
        if given:
            period = _typed(file, f"{field}.period", body["period"], int)
            if period < 0:
                raise ScenarioError(file, f"{field}.period", "must be >= 0", "use 0 for 'only when woken'")
        params = {k: v for k, v in body.items() if k not in _ROLE_RESERVED}
        roles.append((RoleSpec(name, impl, _freeze(params), period or None, given), cls))
    return roles


def _parse_events(file: str, items: Any, dt_s: float) -> list[Event]:
    if items is None:
        return []
    if not isinstance(items, list):
        raise ScenarioError(file, "events", "must be an array of tables", "write [[events]] blocks")
    events = []
    for i, item in enumerate(items):
        field = f"events[{i}]"
        if not isinstance(item, dict) or "action" not in item:
            raise ScenarioError(file, f"{field}.action", "missing", "name the event's action")
        if ("at_tick" in item) == ("at_s" in item):
            raise ScenarioError(file, field, "give exactly one of at_tick and at_s", "write at_tick = N or at_s = T")
        if "at_tick" in item:
            tick = _typed(file, f"{field}.at_tick", item["at_tick"], int)
        else:
            tick = round(_typed(file, f"{field}.at_s", item["at_s"], float) / dt_s)
        if tick < 0:
            raise ScenarioError(file, field, "event time is negative", "use a time >= 0")
        action = _typed(file, f"{field}.action", item["action"], str)
        fields = {k: v for k, v in item.items() if k not in {"at_tick", "at_s", "action"}}
        events.append(Event(tick, action, _freeze(fields)))
    events.sort(key=lambda e: e.tick)
    return events


def load_scenario(name_or_path: str | Path, check: Collection[str] | None = None) -> Scenario:
    """Load and validate a scenario: every role's `check` runs, or only those of the roles named in `check`
    (a process that runs one role of a scenario already checked elsewhere). Raises ScenarioError."""
    path = scenario_path(name_or_path)
    file = str(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(file, "toml", f"not valid TOML ({exc})", "fix the syntax at the given line") from exc
    except OSError as exc:
        raise ScenarioError(file, "scenario", f"cannot be read ({exc})", "check the path and permissions") from exc
    run = _parse_run(file, data.get("run"))
    roles = _parse_roles(file, data.get("roles"))
    events = _parse_events(file, data.get("events"), run["dt_s"])
    wants_events = events or any("director/events" in getattr(cls, "reads", ()) for _, cls in roles)
    if wants_events and all(spec.name != "director" for spec, _ in roles):
        roles.append((RoleSpec("director", DIRECTOR_IMPL), import_impl(DIRECTOR_IMPL, file, "roles.director")))
    sections = {k: _freeze(v) for k, v in data.items() if k not in {"run", "roles", "events"}}
    scenario = Scenario(path=path, name=run["name"], seed=run["seed"], dt_s=run["dt_s"], ticks=run["ticks"],
                        roles=tuple(spec for spec, _ in roles), events=tuple(events),
                        sections=MappingProxyType(sections), description=run["description"])
    check_roles(scenario, check)
    return scenario


def check_roles(scenario: Scenario, roles: Collection[str] | None = None) -> None:
    """Run the `check` of every role of `scenario` (or of those named in `roles`); raises ScenarioError."""
    for spec in scenario.roles:
        if roles is None or spec.name in roles:
            import_impl(spec.impl, str(scenario.path), f"roles.{spec.name}.impl").check(scenario, spec)
