"""The lockstep clock (DESIGN §4): grants ticks, waits for every due role, folds the fingerprint."""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

from bus.codec import CodecError, Envelope
from bus.errors import SimulationError
from bus.fingerprint import GENESIS, fold
from bus.keys import RunKeys
from bus.messages import Done, Grant
from bus.transport import Transport

RECORDER = "recorder"
REGRANT_S = 1.0  # re-send an unanswered grant this often (a lost message must not stall the run)


@dataclass
class RunSummary:
    """What a finished run reports: fingerprint (hex), ticks stepped, sim time, counters of bad input."""

    fingerprint: str
    ticks: int
    last_tick: int
    sim_s: float
    dropped: int
    forged: int
    pauses: int
    steps: dict[str, int] = field(default_factory=dict)
    error: str | None = None


class Conductor:
    """Grants ticks to the roles due, over any Transport.

    required: every role that must be alive (the recorder too, when one records). Roles say hello with
    their first wanted tick and wake-on keys; after each step their done names the next tick they want.
    A required role that vanishes pauses the run; `missing_timeout_s` later the run aborts with an error.
    """

    def __init__(self, keys: RunKeys, transport: Transport, required: list[str], end_tick: int, dt_s: float,
                 missing_timeout_s: float = 30.0, on_finish: Callable[[RunSummary], None] | None = None,
                 on_tick: Callable[[int, Grant], None] | None = None):
        self.keys, self.transport, self.required = keys, transport, sorted(required)
        self.end_tick, self.dt_ns = end_tick, round(dt_s * 1e9)
        self.dt_s = dt_s
        self.missing_timeout_s = missing_timeout_s
        self.on_finish, self.on_tick = on_finish, on_tick
        self.alive: set[str] = set()
        self.hello: dict[str, Done] = {}
        self.next_due: dict[str, int | None] = {}
        self.wakes_on: dict[str, tuple[str, ...]] = {}
        self.latest: dict[str, int] = {}
        self.counters: dict[str, tuple[int, int]] = {}
        self.checkpoints: dict[str, bytes] = {}
        self.fingerprint = GENESIS
        self.grant: Grant | None = None
        self.done: dict[str, Done] = {}
        self.started = False
        self.finished = False
        self.ticks = 0
        self.pauses = 0
        self.steps: dict[str, int] = {}
        self.missing_since: float | None = None
        self._regrant_armed = False
        self.dropped = 0

    # -- wiring -----------------------------------------------------------------------------------------------
    def start(self) -> None:
        t = self.transport
        t.subscribe(self.keys.done_all, self._on_done)
        t.subscribe(self.keys.state_all, self._on_checkpoint)
        t.serve(f"{self.keys.prefix}/state/**", self._serve_checkpoints)
        t.watch_alive(self.keys.alive_all, self._on_alive)
        self.missing_since = time.monotonic()
        self._roll_call()
        self._arm_watchdog()

    def _roll_call(self) -> None:
        """Ask every role present to say hello again (they may have started before this conductor)."""
        self.transport.put(self.keys.ctl("roll_call"), b"")

    def _on_checkpoint(self, keyexpr: str, payload: bytes) -> None:
        """Keep each role's latest checkpoint as it came; it is checked when a restarted role asks."""
        self.checkpoints[self.keys.last_segment(keyexpr)] = bytes(payload)

    def _serve_checkpoints(self, selector: str) -> list[tuple[str, bytes]]:
        replies = []
        for role, payload in sorted(self.checkpoints.items()):
            try:
                owner = Envelope.decode(payload).owner
            except CodecError:
                self.dropped += 1
                continue
            if owner == role:
                replies.append((self.keys.state(role), payload))
        return replies

    # -- presence -----------------------------------------------------------------------------------------------
    def _on_alive(self, keyexpr: str, alive: bool) -> None:
        role = self.keys.last_segment(keyexpr)
        if alive:
            self.alive.add(role)
        else:
            self.alive.discard(role)
            self.hello.pop(role, None)
            leaving = self.grant is not None and self.grant.final and role not in self.grant.due
            if role in self.required and self.started and not self.finished and not leaving:
                self.pauses += 1
                self.missing_since = time.monotonic()

    def missing(self) -> list[str]:
        return [r for r in self.required if r not in self.alive or r not in self.hello]

    def _arm_watchdog(self) -> None:
        self.transport.loop.call_later(0.25, self._watchdog)

    def _watchdog(self) -> None:
        if self.finished:
            return
        missing = self.missing()
        if any(role in self.alive for role in missing):
            self._roll_call()
        if missing and self.missing_since is not None:
            if time.monotonic() - self.missing_since > self.missing_timeout_s:
                tick = self.grant.tick if self.grant else None
                what = "never showed up" if not self.started else "vanished and did not come back"
                self._finish(SimulationError(missing[0], tick, self.keys.alive(missing[0]),
                                             f"required role {what} within {self.missing_timeout_s:g} s "
                                             f"(missing: {', '.join(missing)})"))
                return
        elif self.grant is not None and self.started:
            self._regrant_armed = not self._regrant_armed
            if not self._regrant_armed:  # every second watchdog round: re-send the open grant
                self._publish_grant()
        self._arm_watchdog()

    # -- the clock ----------------------------------------------------------------------------------------------
    def _on_done(self, keyexpr: str, payload: bytes) -> None:
        role = self.keys.last_segment(keyexpr)
        try:
            done = Done.decode(bytes(payload))
        except CodecError:
            self.dropped += 1
            return
        if done.role != role:
            self.dropped += 1
            return
        if done.is_hello:
            self._on_hello(done)
            return
        grant = self.grant
        if grant is None or done.tick != grant.tick or role not in grant.due or role in self.done:
            return
        self.done[role] = done
        self.counters[role] = (done.dropped, done.forged)
        if all(r in self.done for r in grant.due):
            self._close_tick()

    def _on_hello(self, hello: Done) -> None:
        role = hello.role
        self.hello[role] = hello
        if role not in self.next_due or not self.started:
            self.next_due[role] = hello.next
        self.wakes_on[role] = hello.wakes_on
        if not self.missing():
            self.missing_since = None
            if not self.started:
                self.started = True
                self._grant_next(prev=-1, manifest={})
            elif self.grant is not None:
                self._publish_grant()

    def _close_tick(self) -> None:
        grant = self.grant
        digests: dict[str, bytes] = {}
        manifest: dict[str, int] = {}
        for role in grant.due:
            done = self.done[role]
            for key, (seq, dig) in done.writes.items():
                digests[key] = dig
                manifest[key] = seq
            if role != RECORDER:
                self.next_due[role] = done.next
                self.steps[role] = self.steps.get(role, 0) + 1
        if grant.final:
            self._finish(None)
            return
        self.fingerprint = fold(self.fingerprint, grant.tick, digests)
        self.latest.update(manifest)
        self.ticks += 1
        for role, keys in self.wakes_on.items():
            if any(k in manifest for k in keys):
                due = self.next_due.get(role)
                self.next_due[role] = grant.tick + 1 if due is None else min(due, grant.tick + 1)
        if self.on_tick is not None:
            self.on_tick(grant.tick, grant)
        self._grant_next(prev=grant.tick, manifest=manifest)

    def _grant_next(self, prev: int, manifest: dict[str, int]) -> None:
        wanted = [t for t in self.next_due.values() if t is not None and t < self.end_tick]
        recorder = [RECORDER] if RECORDER in self.required and prev >= 0 else []
        if wanted:
            tick = min(wanted)
            due = sorted({r for r, t in self.next_due.items() if t == tick} | set(recorder))
            self.grant = Grant(tick, tick * self.dt_ns, tuple(due), prev, manifest, dict(self.latest),
                               self.fingerprint)
        else:
            self.grant = Grant(self.end_tick, self.end_tick * self.dt_ns, tuple(recorder), prev, manifest,
                               dict(self.latest), self.fingerprint, final=True)
        self.done = {}
        self._publish_grant()
        if self.grant.final and not recorder:
            self._finish(None)

    def _publish_grant(self) -> None:
        self.transport.put(self.keys.grant, self.grant.encode())

    def _finish(self, error: Exception | None) -> None:
        if self.finished:
            return
        self.finished = True
        prev = self.grant.prev if self.grant else -1
        final = Grant(self.end_tick, self.end_tick * self.dt_ns, (), prev, {}, dict(self.latest),
                      self.fingerprint, final=True)
        self.transport.put(self.keys.grant, final.encode())
        summary = RunSummary(
            fingerprint=self.fingerprint.hex(), ticks=self.ticks,
            last_tick=prev, sim_s=self.end_tick * self.dt_s,
            dropped=self.dropped + sum(d for d, _ in self.counters.values()),
            forged=sum(f for _, f in self.counters.values()),
            pauses=self.pauses, steps=dict(sorted(self.steps.items())),
            error=None if error is None else str(error))
        if self.on_finish is not None:
            self.on_finish(summary)
