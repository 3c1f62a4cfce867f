"""The participant API a role author writes against: no I/O, no wall clock, no global state (DESIGN §5)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Mapping

from bus.errors import SimulationError

if TYPE_CHECKING:  # pragma: no cover
    from bus.r250 import R250
    from bus.scenario import RoleSpec, Scenario


@dataclass
class Context:
    """What a participant gets at setup.

    role: its role name; scenario: the loaded Scenario; params: the role's own table of the
    scenario (`[roles.<role>]` without `impl`/`period`); rng: the role's R250 stream; dt_s: seconds
    per tick; run_seed: the run's seed.
    """

    role: str
    scenario: "Scenario"
    params: Mapping[str, Any]
    rng: "R250"
    dt_s: float
    run_seed: int


class Participant:
    """Base class of every role.

    Subclasses set `role` (default name, the scenario may rename), `period` (ticks between steps, or
    None to run only when woken), `reads` ('role/entry' keys it may read) and optionally `wakes_on`
    (keys among `reads` whose change makes it due at the next tick). Lifecycle methods have no-op
    defaults; `step` returns `{entry: value}` and the runtime writes those under the role's own prefix.
    `state_format` names what `state()` returns (e.g. "counters.counter/1"): a checkpoint of another
    implementation, in any language, is restored when both declare the same format, refused when they differ;
    an implementation that declares none starts cold after another one (docs/wire-protocol.md §5).
    """

    role: str = ""
    period: int | None = 1
    reads: tuple[str, ...] = ()
    wakes_on: tuple[str, ...] = ()
    state_format: str | None = None

    @classmethod
    def check(cls, scenario: "Scenario", spec: "RoleSpec") -> None:
        """Validate this role's part of the scenario at load time; raise ScenarioError. No-op default."""

    def setup(self, ctx: Context) -> None:
        """Called once before the first step (and before `restore` when a run resumes)."""

    def step(self, tick: int, bb: "Snapshot") -> dict[str, Any]:
        """One tick: read `bb`, return `{entry: value}` to publish. Default publishes nothing."""
        return {}

    def first_tick(self) -> int | None:
        """The first tick this role is due at; None = only when woken. Default: 0 if periodic."""
        return 0 if self.period else None

    def next_tick(self, tick: int) -> int | None:
        """After stepping at `tick`, the next tick it wants; None = only when woken."""
        return tick + self.period if self.period else None

    def state(self) -> dict[str, Any]:
        """A checkpoint of everything `step` depends on (the R250 state included). Default: empty."""
        return {}

    def restore(self, state: dict[str, Any]) -> None:
        """Resume from a checkpoint made by `state` (called after `setup`)."""


@dataclass
class Entry:
    """A replica's copy of one blackboard entry: the decoded value, the tick and seq it was written at."""

    value: Any
    tick: int
    seq: int


@dataclass
class Snapshot:
    """A read-only view of the blackboard as of the end of the previous tick (Jacobi semantics).

    Reading a key the role did not declare in `reads` is a SimulationError. `injected` holds what the
    conductor handed this role from outside the run for this tick (the director: the operator's events).
    """

    role: str
    tick: int
    declared: frozenset[str]
    entries: Mapping[str, Entry]
    injected: tuple = ()

    def _check(self, key: str) -> None:
        if key not in self.declared:
            raise SimulationError(self.role, self.tick, key,
                                  "read of a key not declared in `reads`; add it to the role's reads")

    def get(self, key: str, default: Any = None) -> Any:
        """The entry's value, or `default` when it has not been written yet."""
        self._check(key)
        entry = self.entries.get(key)
        return default if entry is None else entry.value

    def __getitem__(self, key: str) -> Any:
        self._check(key)
        entry = self.entries.get(key)
        if entry is None:
            raise SimulationError(self.role, self.tick, key, "entry has not been written yet; use bb.get(key, default)")
        return entry.value

    def written_at(self, key: str) -> int | None:
        """The tick at which the entry was last written, None when never."""
        self._check(key)
        entry = self.entries.get(key)
        return None if entry is None else entry.tick

    def changed(self, key: str) -> bool:
        """True when the entry was written in the tick just before this one."""
        written = self.written_at(key)
        return written is not None and written == self.tick - 1
