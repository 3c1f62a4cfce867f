"""Replay and re-simulation: live roles run their current code, the others play the recording; outputs compared."""
from __future__ import annotations

import hashlib
import math
import tempfile
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import MappingProxyType
from typing import Any, Iterator

import numpy as np

from bus.codec import Envelope, decode_value
from bus.conductor import DIRECTOR
from bus.foreign import bridged
from recorder.errors import RecordingError
from recorder.playback import IMPL as PLAYBACK_IMPL
from recorder.reader import RunReader, TickRecord
from recorder.writer import package_versions
from scenarios.loader import SCENARIOS_DIR
from scenarios.model import RoleSpec


@dataclass(frozen=True)
class Divergence:
    """Where a replay first differs from its recording: the tick, the key ('role/entry' or 'clock/grant'
    for a different schedule), the role responsible and what differs."""

    tick: int
    key: str
    role: str
    problem: str


@dataclass(frozen=True)
class ReplayResult:
    """fingerprint: hex chain after the last replayed tick; recorded_fingerprint: the recording's at that
    tick; equal: no divergence and equal chains; differing: {key: ticks at which it differed};
    max_abs_difference: {key or key.field: largest difference of a numeric leaf over the differing
    ticks}, for keys (and top-level fields of dict values) whose values kept their shape."""

    fingerprint: str
    recorded_fingerprint: str
    equal: bool
    first_divergence: Divergence | None
    ticks: int
    last_tick: int | None
    live: tuple[str, ...]
    played: tuple[str, ...]
    differing: dict[str, int] = field(default_factory=dict)
    max_abs_difference: dict[str, float] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()

    def as_dict(self) -> dict[str, Any]:
        divergence = self.first_divergence
        return {"fingerprint": self.fingerprint, "recorded_fingerprint": self.recorded_fingerprint,
                "equal": self.equal, "ticks": self.ticks, "last_tick": self.last_tick, "live": list(self.live),
                "played": list(self.played), "differing": self.differing,
                "max_abs_difference": self.max_abs_difference, "warnings": list(self.warnings),
                "first_divergence": None if divergence is None else {
                    "tick": divergence.tick, "key": divergence.key, "role": divergence.role,
                    "problem": divergence.problem}}


def max_abs_difference(a: Any, b: Any, angle: bool = False) -> float | None:
    """Largest |a - b| over the numeric leaves of two values of the same shape; None when shapes differ.

    Leaves under a map key ending in `_rad` (or all leaves, with angle=True) are angles: their
    difference is wrapped to [-pi, pi] first.
    """
    if angle and isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        return abs(math.remainder(float(a) - float(b), math.tau))
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        if not (isinstance(a, np.ndarray) and isinstance(b, np.ndarray)) or a.shape != b.shape:
            return None
        if a.size == 0:
            return 0.0
        delta = a.astype(np.float64) - b.astype(np.float64)
        if angle:
            delta = (delta + math.pi) % math.tau - math.pi
        return float(np.max(np.abs(delta)))
    if isinstance(a, bool) or isinstance(b, bool):
        return 0.0 if a == b else None
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return abs(float(a) - float(b))
    if isinstance(a, dict) and isinstance(b, dict):
        if set(a) != set(b):
            return None
        parts = [max_abs_difference(a[k], b[k], angle or k.endswith("_rad")) for k in sorted(a)]
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return None
        parts = [max_abs_difference(x, y, angle) for x, y in zip(a, b)]
    else:
        return 0.0 if a == b else None
    if any(p is None for p in parts):
        return None
    return max(parts, default=0.0)


class _Comparer:
    """A tick sink of the replayed run: compares each closed tick with the recorded one."""

    def __init__(self, recorded: Iterator[TickRecord], last_tick: int):
        self.recorded = recorded
        self.last_tick = last_tick
        self.current: TickRecord | None = next(recorded, None)
        self.first: Divergence | None = None
        self.differing: dict[str, int] = {}
        self.differences: dict[str, float | None] = {}
        self.replayed_last: int | None = None
        self.ticks = 0

    def _diverge(self, tick: int, key: str, role: str, problem: str) -> None:
        self.differing[key] = self.differing.get(key, 0) + 1
        if self.first is None:
            self.first = Divergence(tick, key, role, problem)

    def _schedule_role(self, recorded_grant: bytes | None, replayed_grant: bytes | None) -> str:
        recorded = set(decode_value(recorded_grant).get("due", ())) if recorded_grant else set()
        replayed = set(decode_value(replayed_grant).get("due", ())) if replayed_grant else set()
        changed = sorted(recorded ^ replayed)
        return changed[0] if changed else "conductor"

    def _difference(self, name: str, was: Any, now: Any, angle: bool = False) -> None:
        difference = max_abs_difference(was, now, angle)
        previous = self.differences.get(name, 0.0)
        self.differences[name] = None if difference is None or previous is None else max(previous, difference)

    def write_tick(self, tick: int, sim_ns: int, grant: bytes, writes: list[tuple[str, bytes]],
                   fingerprint: bytes) -> None:
        self.ticks += 1
        self.replayed_last = tick
        while self.current is not None and self.current.tick < tick:
            self._diverge(self.current.tick, "clock/grant", self._schedule_role(self.current.grant, None),
                          "recorded tick was not granted in the replay")
            self.current = next(self.recorded, None)
        if self.current is None or self.current.tick > tick:
            self._diverge(tick, "clock/grant", self._schedule_role(None, grant),
                          "the replay granted a tick that was not recorded")
            return
        recorded = dict(self.current.writes)
        replayed = dict(writes)
        for key in sorted(set(recorded) | set(replayed)):
            if recorded.get(key) == replayed.get(key):
                continue
            role = key.split("/", 1)[0]
            if key not in replayed:
                self._diverge(tick, key, role, "recorded write missing in the replay")
            elif key not in recorded:
                self._diverge(tick, key, role, "write not in the recording")
            else:
                self._diverge(tick, key, role, "value differs")
                was, now = Envelope.decode(recorded[key]).v, Envelope.decode(replayed[key]).v
                self._difference(key, was, now)
                if isinstance(was, dict) and isinstance(now, dict):
                    for name in sorted(set(was) & set(now)):
                        self._difference(f"{key}.{name}", was[name], now[name], name.endswith("_rad"))
        self.current = next(self.recorded, None)

    def finish(self) -> None:
        while self.current is not None and self.current.tick <= self.last_tick:
            self._diverge(self.current.tick, "clock/grant", self._schedule_role(self.current.grant, None),
                          "recorded tick was not granted in the replay")
            self.current = next(self.recorded, None)

    def flush(self) -> None:
        pass

    def close(self, summary: dict) -> None:
        pass


def environment_changes(reader: RunReader) -> list[str]:
    """Differences between the recording's scenario files and package versions and today's."""
    notes = []
    source = reader.metadata.get("scenario_source", "")
    if source:
        folder = (SCENARIOS_DIR / source).parent
        changed = [name for name, sha in reader.metadata["attachments"].items()
                   if not (folder / name).is_file() or hashlib.sha256((folder / name).read_bytes()).hexdigest() != sha]
        if changed:
            notes.append(f"the recording was made with another version of scenario {source} "
                         f"({', '.join(sorted(changed))} differ); replaying the recorded version")
    now = package_versions()
    for name, recorded in sorted(reader.metadata.get("versions", {}).items()):
        if now.get(name) != recorded:
            notes.append(f"recorded with {name} {recorded}, replaying with {now.get(name)}; results may differ")
    return notes


def recorded_swaps(reader: RunReader, live_roles: tuple[str, ...], last_tick: int) -> list:
    """The hot-swaps of live roles in the recording, to carry out again at the same ticks."""
    from bus.inproc import Swap
    return [Swap(e.payload["role"], e.payload["impl"], e.tick) for e in reader.events()
            if e.kind == "swap" and e.payload.get("role") in live_roles and e.tick <= last_tick]


def recorded_injections(reader: RunReader, live_roles: tuple[str, ...], last_tick: int) -> list:
    """The operator's events in the recording, to hand a live director again at the same ticks."""
    if DIRECTOR not in live_roles:
        return []  # a played director repeats its recorded output, operator events included
    return [(e.tick, list(e.payload["events"])) for e in reader.events()
            if e.kind == "operator" and e.tick <= last_tick]


def replay(recording: str | Path, live: list[str] | None = None, until: int | None = None,
           impl_overrides: dict[str, str] | None = None, workdir: Path | None = None) -> ReplayResult:
    """Re-run a recording: roles in `live` (default: all) run their current code (or `impl_overrides[role]`,
    'module:Class', else the implementation the run was given with `simrob run --impl`), the others play their recorded outputs; every tick up to `until` (default: the last
    recorded tick) is compared key by key. Raises RecordingError for bad input."""
    from bus.inproc import run_scenario

    reader = RunReader(recording, quiet=True)
    notes = list(reader.warnings) + environment_changes(reader)
    path = reader.segments[0]
    if reader.last_tick is None:
        raise RecordingError(str(path), "holds no complete tick", "record the run again")
    with tempfile.TemporaryDirectory(prefix="simrob-replay-") as tmp:
        scenario = reader.scenario(Path(workdir or tmp))
        roles = scenario.role_names
        if list(roles) != list(reader.metadata["roles"]):
            raise RecordingError(str(path), f"records roles {reader.metadata['roles']}, its scenario has {list(roles)}",
                                 "replay with the simrob version that recorded it")
        live_roles = tuple(roles) if live is None else tuple(dict.fromkeys(live))
        unknown = [r for r in live_roles if r not in roles]
        if unknown:
            raise RecordingError(str(path), f"has no role {unknown[0]!r}", f"use one of: {', '.join(roles)}")
        given = dict(impl_overrides or {})
        not_live = [r for r in given if r not in live_roles]
        if not_live:
            raise RecordingError(str(path), f"an implementation is given for role {not_live[0]!r}, which is not live",
                                 f"add --live {not_live[0]}")
        recorded = {r: i for r, i in reader.metadata.get("impls", {}).items() if r in live_roles}
        overrides = {**recorded, **given}   # the run's own `--impl` choices, unless told otherwise
        last = reader.last_tick if until is None else min(until, reader.last_tick)
        if last < 0:
            raise RecordingError(str(path), f"--until {until} is before the first tick", "give a tick >= 0")
        played = tuple(r for r in roles if r not in live_roles)
        specs = tuple(RoleSpec(spec.name, PLAYBACK_IMPL,
                               MappingProxyType({"recording": str(Path(recording).resolve()), "role": spec.name}))
                      if spec.name in played else spec for spec in scenario.roles)
        resim = replace(scenario, roles=specs, ticks=last + 1, seed=reader.metadata["seed"])
        comparer = _Comparer(reader.ticks(), last)
        with bridged():  # a live Rust role steps in-process through its binary's stdio bridge
            run = run_scenario(resim, sinks=[comparer], run_id=reader.metadata["run_id"], impl_overrides=overrides,
                               swaps=recorded_swaps(reader, live_roles, last),
                               injections=recorded_injections(reader, live_roles, last))
        comparer.finish()
    replayed_last = comparer.replayed_last
    recorded_fp = reader.fingerprint_at(last)
    equal = comparer.first is None and recorded_fp is not None and run.fingerprint == recorded_fp.hex()
    differences = {k: v for k, v in sorted(comparer.differences.items()) if v is not None}
    return ReplayResult(fingerprint=run.fingerprint, recorded_fingerprint=recorded_fp.hex() if recorded_fp else "",
                        equal=equal, first_divergence=comparer.first, ticks=comparer.ticks, last_tick=replayed_last,
                        live=live_roles, played=played, differing=dict(sorted(comparer.differing.items())),
                        max_abs_difference=differences, warnings=tuple(notes))
