"""The recorder's place in the lockstep: persists each closed tick to its sinks before the run moves on."""
from __future__ import annotations

import time
import uuid
from dataclasses import replace
from typing import Callable, Protocol

from bus.codec import CodecError, Envelope, decode_value, encode_value
from bus.conductor import RECORDER
from bus.keys import RunKeys
from bus.messages import Done, Grant
from bus.node import Fetcher, Replica, own_checkpoint
from bus.timing import TickTimes
from bus.transport import Transport


class TickSink(Protocol):
    """Where closed ticks go (an MCAP writer, an observer): called in tick order, once per tick."""

    def write_tick(self, tick: int, sim_ns: int, grant: bytes, writes: list[tuple[str, bytes]],
                   fingerprint: bytes) -> None: ...
    def flush(self) -> None: ...
    def close(self, summary: dict) -> None: ...


class RecordNode:
    """The `recorder` role: due at every grant, it persists the previous tick (named by the grant's
    manifest, with the grant's fingerprint) and only then answers done, so no tick is ever missed."""

    def __init__(self, keys: RunKeys, transport: Transport, sinks: list[TickSink], checkpoints: bool = True,
                 lockstep: bool = True, open_sinks: Callable[[bool], list[TickSink]] | None = None):
        """lockstep=False makes a tap: it follows every closed tick (e.g. for a viewer) but the run does
        not wait for it, and it says nothing on the bus. open_sinks(resumed) opens the sinks once it is
        known whether this recorder continues a run (a checkpoint was found) or starts a new one."""
        self.keys, self.transport, self.sinks, self.checkpoints = keys, transport, list(sinks), checkpoints
        self.open_sinks = open_sinks
        self.lockstep = lockstep
        self.replica = Replica(keys, decode_values=False)
        self.grants: dict[int, bytes] = {}
        self.pending: Grant | None = None
        self.persisted = -1
        self.last_done: Done | None = None
        self.finished = False
        self.fetcher = Fetcher(keys, transport, self.replica,
                               lambda: self._missing(self.pending) if self.pending else [], self._try_persist)
        self.summary: dict = {}
        self.announced = False
        self.events: list[tuple[str, int, dict]] = []
        self.sim_ns_per_tick: int | None = None    # known once a tick is persisted
        self.written: set[tuple[str, int, bytes]] = set()   # events written, each once (answers are re-sent)
        self.resumed_at = -1                         # a restarted recorder's events up to here are in its last segment
        self.instance = uuid.uuid4().hex
        self.times = TickTimes()

    def start(self) -> None:
        t = self.transport
        t.subscribe(self.keys.grant, lambda _k, p: self._on_grant(p))
        t.subscribe(self.keys.bb_all, self._on_sample)
        if not self.lockstep:
            return
        t.subscribe(self.keys.ctl("roll_call"), lambda _k, _p: self._announce())
        t.subscribe(self.keys.ctl("swapped"), lambda k, p: self._on_event("swap", p))
        t.subscribe(self.keys.ctl("fault"), lambda k, p: self._on_event("fault", p))
        t.subscribe(self.keys.ctl("operator"), lambda k, p: self._on_event("operator", p))
        if self.checkpoints:
            t.query(self.keys.state(RECORDER), self._on_checkpoint)
        else:
            self._hello()

    def _on_checkpoint(self, replies: list[tuple[str, bytes]]) -> None:
        state = own_checkpoint(replies, RECORDER)
        if state is not None:
            self.persisted = self.resumed_at = state["persisted"]
            self.grants = {int(t): bytes(g) for t, g in state["grants"]}
            self.last_done = Done.decode(state["done"])
        self._hello()

    def _open(self) -> None:
        if self.open_sinks is not None:
            self.sinks += self.open_sinks(self.last_done is not None)
            self.open_sinks = None

    def _hello(self) -> None:
        self._open()
        self.transport.declare_alive(self.keys.alive(RECORDER, self.instance))
        self.announced = True
        self._announce()

    def _announce(self) -> None:
        if not self.announced:
            return
        if self.last_done is not None and self.last_done.checkpoint:
            self.transport.put(self.keys.done(RECORDER), self.last_done.encode())
        hello = Done(RECORDER, -1, {}, None, (), impl="recorder",
                     extra={"resumed_at": self.persisted, "instance": self.instance})
        self.transport.put(self.keys.done(RECORDER), hello.encode())

    def _on_event(self, kind: str, payload: bytes) -> None:
        """A hot-swap, a fault or an operator's events the conductor announced: recorded just before the tick
        it names."""
        try:
            event = decode_value(bytes(payload))
            tick = int(event["tick"])
            event["role"]
        except (CodecError, KeyError, TypeError, ValueError):
            self.replica.dropped += 1
            return
        if (kind, tick, event) in self.events:
            return
        if tick > self.persisted:
            self.events.append((kind, tick, event))
        elif self.sim_ns_per_tick is not None and tick > self.resumed_at:
            # announced on another key than the grants, it can arrive after a later grant made this
            # recorder persist its tick: written now, at its own tick's time, rather than lost
            self._write_event(kind, tick, event)

    def _write_events(self, up_to_tick: int, sim_ns_per_tick: int) -> None:
        self.sim_ns_per_tick = sim_ns_per_tick
        due = sorted((e for e in self.events if e[1] <= up_to_tick), key=lambda e: (e[1], e[2]["role"]))
        self.events = [e for e in self.events if e[1] > up_to_tick]
        for kind, tick, payload in due:
            self._write_event(kind, tick, payload)

    def _write_event(self, kind: str, tick: int, payload: dict) -> None:
        once = (kind, tick, encode_value(payload))
        if once in self.written:
            return
        self.written.add(once)
        for sink in self.sinks:
            write_event = getattr(sink, "write_event", None)
            if write_event is not None:
                write_event(kind, tick, tick * self.sim_ns_per_tick, payload)

    def _on_sample(self, keyexpr: str, payload: bytes) -> None:
        started = time.perf_counter()
        accepted = self.replica.accept(keyexpr, payload)
        self.times.add("codec", started)
        if accepted is not None and self.pending is not None:
            self._try_persist()

    def _on_grant(self, payload: bytes) -> None:
        started = time.perf_counter()
        try:
            grant = Grant.decode(bytes(payload))
        except CodecError:
            self.replica.dropped += 1
            return
        finally:
            self.times.add("codec", started)
        if not grant.final:
            self.grants.setdefault(grant.tick, bytes(payload))
        if RECORDER not in grant.due and not (not self.lockstep and grant.prev >= 0):
            if grant.final and not grant.due:
                self.summary = {"fingerprint": grant.fingerprint.hex(), "last_tick": grant.prev}
                self.finished = True
            return
        if grant.prev <= self.persisted:
            if self.last_done is not None and self.last_done.tick == grant.tick:
                self.transport.put(self.keys.done(RECORDER), self.last_done.encode())
            return
        self.times.grant_seen()
        self.pending = grant
        self._try_persist()

    def _missing(self, grant: Grant) -> list[str]:
        return [k for k, s in grant.manifest.items() if not self.replica.has(k, s)]

    def _try_persist(self) -> None:
        grant = self.pending
        if grant is None:
            return
        if self._missing(grant):
            self.fetcher.schedule()
            return
        self.pending = None
        now = time.perf_counter()
        writes = [(k, self.replica.payload(k, grant.manifest[k])) for k in sorted(grant.manifest)]
        closed = self.grants[grant.prev]
        sim_ns = Grant.decode(closed).sim_ns
        self._write_events(grant.prev, (grant.sim_ns - sim_ns) // max(1, grant.tick - grant.prev))
        for sink in self.sinks:
            sink.write_tick(grant.prev, sim_ns, closed, writes, grant.fingerprint)
            sink.flush()
        now = self.times.add("sink", now)
        self.persisted = grant.prev
        for old in [t for t in self.grants if t < grant.prev]:
            del self.grants[old]
        if not self.lockstep:
            return
        done = Done(RECORDER, grant.tick, {}, None, (), self.replica.dropped, self.replica.forged, "recorder")
        if self.checkpoints:
            state = {"persisted": self.persisted, "done": done.encode(),
                     "grants": [[t, g] for t, g in sorted(self.grants.items())]}
            done = replace(done, checkpoint=Envelope(grant.tick, RECORDER, grant.tick + 1, state).encode())
        self.last_done = done
        encoded = done.encode()
        now = self.times.add("codec", now)
        self.transport.put(self.keys.done(RECORDER), encoded)
        self.times.add("transport", now)
        self.times.done_sent()

    def close(self) -> None:
        """Close every sink with the run's deterministic summary (fingerprint, last tick) and leave."""
        for sink in self.sinks:
            sink.close(self.summary)
        self.transport.close()
