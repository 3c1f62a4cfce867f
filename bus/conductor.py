"""The lockstep clock (DESIGN §4): grants ticks, waits for every due role, folds the fingerprint."""
from __future__ import annotations

import logging
import os
import time
from pathlib import Path
from dataclasses import dataclass, field, replace
from typing import Callable

from bus.codec import CodecError, Envelope, decode_value, encode_value, peek_envelope
from bus.errors import SimulationError
from bus.fingerprint import GENESIS, fold
from bus.keys import RunKeys
from bus.messages import Done, Grant
from bus.timing import TickTimes
from bus.transport import Transport

RECORDER = "recorder"
DIRECTOR = "director"  # the role that publishes scheduled and operator events
STALL_REPORT_S = 5.0  # say which roles hold a tick up once it has been open this long
log = logging.getLogger("simrob.conductor")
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
    faults: list[dict] = field(default_factory=list)
    times: dict = field(default_factory=dict)  # the conductor's TickTimes (wall-clock facts, not compared)


class Conductor:
    """Grants ticks to the roles due, over any Transport.

    required: every role that must be alive (the recorder too, when one records). Roles say hello with
    their first wanted tick and wake-on keys; after each step their done names the next tick they want.
    A required role that vanishes pauses the run; `missing_timeout_s` later the run aborts with an error.
    The operator's events (`P/ctl/event`) go to the director with the next tick granted (`Grant.inject`)
    and are announced on `P/ctl/operator`, so that the recorder keeps them and a replay repeats them.
    """

    def __init__(self, keys: RunKeys, transport: Transport, required: list[str], end_tick: int, dt_s: float,
                 missing_timeout_s: float = 30.0, on_finish: Callable[[RunSummary], None] | None = None,
                 on_tick: Callable[[int, Grant], None] | None = None, state_path: Path | None = None,
                 injections: list[tuple[int, list[dict]]] | None = None):
        """state_path: a file the conductor saves its state to at every grant; a conductor started on an
        existing one resumes the run where the previous one stopped (crash recovery). injections: operator
        events to hand the director at given ticks, `[(tick, [event, ...])]` (a replay's recorded ones)."""
        self.keys, self.transport, self.required = keys, transport, sorted(required)
        self.state_path = state_path
        self.end_tick, self.dt_ns = end_tick, round(dt_s * 1e9)
        self.dt_s = dt_s
        self.missing_timeout_s = missing_timeout_s
        self.on_finish, self.on_tick = on_finish, on_tick
        self.alive_instances: dict[str, set[str]] = {}
        self.hello: dict[str, Done] = {}
        self.next_due: dict[str, int | None] = {}
        self.wakes_on: dict[str, tuple[str, ...]] = {}
        self.latest: dict[str, int] = {}
        self.counters: dict[str, tuple[int, int]] = {}
        self.checkpoints: dict[str, tuple[int, bytes]] = {}  # role -> its last full checkpoint: tick, bytes
        self.checkpoint_done: dict[str, Done] = {}  # role -> a later done whose checkpoint is the same but for it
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
        self.times = TickTimes()  # codec: done decoding, folding, grant encoding; step: scheduling
        self.dropped = 0
        self.swap_requests: dict[str, dict] = {}   # nonce -> request: a role may have several, at other ticks
        self.swaps_asked = False                   # the waiting instances' requests were queried (see start)
        self.swapping: dict | None = None      # the swap in progress: role, impl, nonce, tick, phase
        self.swaps: list[dict] = []            # swaps done: role, impl, tick (the first tick of the new one)
        self.faults: list[dict] = []           # roles that vanished or came back: role, kind, tick
        self.vanished: set[str] = set()
        self.instances: dict[str, str] = {}    # role -> the instance id that holds it
        self.last_progress = time.monotonic()
        self.injections: dict[int, list[dict]] = {}  # tick -> operator events for the director (replay)
        for tick, events in injections or []:
            self.injections.setdefault(int(tick), []).extend(events)
        self.operator_requests: list[dict] = []      # {nonce, events} received, for the next grant
        self.operator_done: dict[str, bytes] = {}    # nonce -> its announcement (a re-sent request gets it again)

    # -- wiring -----------------------------------------------------------------------------------------------
    # -- crash recovery -------------------------------------------------------------------------------------------
    def _save(self) -> None:
        if self.state_path is None:
            return
        state = {"grant": self.grant.encode(), "fingerprint": self.fingerprint, "latest": self.latest,
                 "next_due": self.next_due, "wakes_on": {r: list(k) for r, k in self.wakes_on.items()},
                 "counters": {r: list(c) for r, c in self.counters.items()}, "ticks": self.ticks,
                 "steps": self.steps, "pauses": self.pauses, "dropped": self.dropped,
                 "swaps": [{k: v for k, v in s.items() if k != "wall_s"} for s in self.swaps]}
        partial = self.state_path.with_suffix(".partial")
        partial.write_bytes(encode_value(state))
        os.replace(partial, self.state_path)

    def _load(self) -> bool:
        """Resume from `state_path` when it holds a run in progress; False when there is nothing to resume."""
        if self.state_path is None or not self.state_path.is_file():
            return False
        state = decode_value(self.state_path.read_bytes())
        self.grant = Grant.decode(state["grant"])
        self.fingerprint, self.latest = state["fingerprint"], dict(state["latest"])
        self.next_due = dict(state["next_due"])
        self.wakes_on = {r: tuple(k) for r, k in state["wakes_on"].items()}
        self.counters = {r: tuple(c) for r, c in state["counters"].items()}
        self.ticks, self.steps, self.dropped = state["ticks"], dict(state["steps"]), state["dropped"]
        self.pauses = state["pauses"] + 1
        self.swaps = list(state["swaps"])
        self.started = True
        return True

    def start(self) -> None:
        resumed = self._load()
        if resumed and self.grant.final and not self.grant.due:
            self._finish(None)
            return
        t = self.transport
        t.subscribe(self.keys.done_all, self._on_done)
        t.serve(f"{self.keys.prefix}/state/**", self._serve_checkpoints)
        t.watch_alive(self.keys.alive_all, self._on_alive)
        t.subscribe(self.keys.ctl("swap/*"), self._on_swap_request)
        t.query(self.keys.ctl("swap/*"), self._on_waiting_swaps)
        t.subscribe(self.keys.ctl("event"), self._on_operator_request)
        self.missing_since = time.monotonic()
        self._roll_call()
        if resumed:
            self._fault("conductor", "restarted")
        self._arm_watchdog()

    def _welcome(self, role: str, instance: str) -> None:
        """Tell the instances of `role` which one of them holds it (only that one steps)."""
        self.transport.put(self.keys.ctl(f"welcome/{role}"), encode_value({"holder": instance}))

    def _fault(self, role: str, kind: str, **facts) -> None:
        """Announce a fault (the recorder writes it to the recording's events/fault channel)."""
        record = {"role": role, "kind": kind, "tick": self.grant.tick if self.grant else 0, **facts}
        self.faults.append(record)
        self.transport.put(self.keys.ctl("fault"), encode_value(record))

    def _roll_call(self) -> None:
        """Ask every role present to say hello again (they may have started before this conductor)."""
        self.transport.put(self.keys.ctl("roll_call"), b"")

    def _keep_checkpoint(self, role: str, done: Done) -> None:
        """Keep a role's latest checkpoint: one in full as it came (its envelope's header checked, the rest
        decoded only when served); `checkpoint_since` = T, the last full one (of a tick >= T) with this done."""
        if done.checkpoint:
            try:
                tick, owner, _seq = peek_envelope(done.checkpoint)
            except CodecError:
                self.dropped += 1
                return
            if owner != role or tick != done.tick:
                self.dropped += 1
                return
            self.checkpoints[role] = (tick, done.checkpoint)
            self.checkpoint_done.pop(role, None)
            return
        full = self.checkpoints.get(role)
        if full is None or not done.checkpoint_since <= full[0] <= done.tick:
            self.dropped += 1
            log.error("role %r: the done of tick %d keeps the checkpoint of tick %d, which %s; a restart of the "
                      "role would not find it (%s)", role, done.tick, done.checkpoint_since,
                      "never came" if full is None else f"is not the last one kept (tick {full[0]})",
                      self.keys.state(role))
            return
        self.checkpoint_done[role] = done

    def checkpoint_of(self, role: str) -> bytes:
        """The envelope served at P/state/<role>: the last full checkpoint, with the tick and the done of a
        later step that changed nothing else (the same bytes as the role would have sent in full)."""
        tick, payload = self.checkpoints[role]
        later = self.checkpoint_done.get(role)
        if later is None:
            return payload
        envelope = Envelope.decode(payload)
        if not isinstance(envelope.v, dict):
            raise CodecError("a checkpoint is a map")
        checkpoint = {**envelope.v, "tick": later.tick, "done": replace(later, checkpoint_since=None).encode()}
        return Envelope(later.tick, role, later.tick + 1, checkpoint).encode()

    def _serve_checkpoints(self, selector: str) -> list[tuple[str, bytes]]:
        served = []
        for role in sorted(self.checkpoints):
            try:
                served.append((self.keys.state(role), self.checkpoint_of(role)))
            except CodecError as exc:
                self.dropped += 1
                log.error("role %r: the checkpoint kept at %s is malformed (%s); not served", role,
                          self.keys.state(role), exc)
        return served

    # -- hot-swap -------------------------------------------------------------------------------------------------
    def _on_swap_request(self, keyexpr: str, payload: bytes) -> None:
        role = self.keys.last_segment(keyexpr)
        try:
            request = decode_value(bytes(payload))
            nonce, impl, at_tick = request["nonce"], request["impl"], request.get("at_tick")
        except (CodecError, KeyError, TypeError):
            self.dropped += 1
            return
        if (role not in self.required or role == RECORDER or not isinstance(nonce, str) or not isinstance(impl, str)
                or not (at_tick is None or isinstance(at_tick, int))):
            self.dropped += 1
            return
        self.swap_requests[nonce] = {"role": role, "nonce": nonce, "impl": impl, "at_tick": at_tick}

    def _on_waiting_swaps(self, replies: list[tuple[str, bytes]]) -> None:
        """The requests of the new instances already waiting when this conductor started, asked before any
        grant: a request made before the run starts is carried out at its tick whenever its roll-call
        answer would have arrived."""
        for keyexpr, payload in replies:
            self._on_swap_request(keyexpr, payload)
        self.swaps_asked = True
        self._all_present()

    def _due_swap(self, tick: int) -> dict | None:
        """The swap to carry out before granting `tick`, if one was asked for by then."""
        due = [r for r in self.swap_requests.values() if r["at_tick"] is None or r["at_tick"] <= tick]
        return min(due, key=lambda r: (r["role"], -1 if r["at_tick"] is None else r["at_tick"], r["nonce"]),
                   default=None)

    def _begin_swap(self, request: dict, tick: int) -> None:
        """Between two ticks: retire the running instance, then hand the role to the new one."""
        del self.swap_requests[request["nonce"]]
        self.swapping = {**request, "tick": tick, "phase": "retiring", "since": time.monotonic()}
        self.transport.put(self.keys.ctl(f"retire/{request['role']}"), encode_value({"nonce": request["nonce"]}))
        if not self.is_alive(request["role"]):
            self._hand_over()

    def _hand_over(self) -> None:
        self.swapping["phase"] = "handing over"
        role = self.swapping["role"]
        self.transport.put(self.keys.ctl(f"takeover/{role}"), encode_value({"nonce": self.swapping["nonce"]}))

    def _swap_done(self) -> None:
        swap = self.swapping
        self.swapping = None
        record = {"role": swap["role"], "impl": swap["impl"], "tick": swap["tick"],
                  "wall_s": time.monotonic() - swap["since"]}
        self.swaps.append(record)
        self.transport.put(self.keys.ctl("swapped"), encode_value({k: record[k] for k in ("role", "impl", "tick")}))
        self._grant_next(prev=self.grant.prev, manifest=self.grant.manifest)

    # -- operator events ---------------------------------------------------------------------------------------
    def _on_operator_request(self, _keyexpr: str, payload: bytes) -> None:
        """`{nonce, events: [{action, ...}]}` from `simrob goal` / `simrob edit`: refused with a reason on
        `P/ctl/operator_refused` when malformed or when the run has no director to publish it."""
        try:
            request = decode_value(bytes(payload))
            nonce, events = request["nonce"], request["events"]
        except (CodecError, KeyError, TypeError):
            self.dropped += 1
            return
        if not isinstance(nonce, str) or not isinstance(events, list) or not events or not all(
                isinstance(e, dict) and isinstance(e.get("action"), str) for e in events):
            self.dropped += 1
            self._refuse_operator(nonce if isinstance(nonce, str) else "", "events must be a non-empty list of "
                                  "{action, ...} maps")
            return
        if nonce in self.operator_done:
            self.transport.put(self.keys.ctl("operator"), self.operator_done[nonce])
            return
        if any(request["nonce"] == nonce for request in self.operator_requests):
            return
        if DIRECTOR not in self.required:
            self._refuse_operator(nonce, "this run has no director role to publish events")
            return
        if self.finished or (self.grant is not None and self.grant.final):
            self._refuse_operator(nonce, "the run has ended")
            return
        self.operator_requests.append({"nonce": nonce, "events": events})

    def _refuse_operator(self, nonce: str, reason: str) -> None:
        self.transport.put(self.keys.ctl("operator_refused"), encode_value({"nonce": nonce, "reason": reason}))

    def _take_injections(self, tick: int) -> list[dict]:
        """The operator events the director publishes at `tick`: scheduled ones, then those received."""
        events = self.injections.pop(tick, [])
        nonces = [request["nonce"] for request in self.operator_requests]
        for request in self.operator_requests:
            events.extend(request["events"])
        self.operator_requests = []
        if events:  # announced for the recording (a replay's scheduled ones too, so a re-recording keeps them)
            announcement = encode_value({"role": DIRECTOR, "tick": tick, "events": events, "nonces": nonces})
            for nonce in nonces:
                self.operator_done[nonce] = announcement
            self.transport.put(self.keys.ctl("operator"), announcement)
        return events

    # -- presence -----------------------------------------------------------------------------------------------
    def _on_alive(self, keyexpr: str, alive: bool) -> None:
        role, instance = keyexpr.split("/")[-2:]
        present = self.alive_instances.setdefault(role, set())
        if alive:
            present.add(instance)
            if role in self.hello:  # its hello came before its liveliness token
                self._all_present()
            return
        present.discard(instance)
        if self.instances.get(role, instance) != instance:
            return  # not the instance that holds the role (a refused newcomer, or one already replaced)
        self.hello.pop(role, None)
        if self.swapping and self.swapping["role"] == role and self.swapping["phase"] == "retiring":
            self._hand_over()
            return
        leaving = self.grant is not None and self.grant.final and role not in self.grant.due
        if role in self.required and self.started and not self.finished and not leaving:
            self.pauses += 1
            self.missing_since = time.monotonic()
            if role not in self.vanished:
                self.vanished.add(role)
                self._fault(role, "vanished")

    def is_alive(self, role: str) -> bool:
        """The instance holding `role` is present (before one holds it: any instance is)."""
        present = self.alive_instances.get(role, set())
        holder = self.instances.get(role)
        return holder in present if holder is not None else bool(present)

    def missing(self) -> list[str]:
        return [r for r in self.required if not self.is_alive(r) or r not in self.hello]

    def _arm_watchdog(self) -> None:
        self.transport.loop.call_later(0.25, self._watchdog)

    def _watchdog(self) -> None:
        if self.finished:
            return
        if self.swapping and time.monotonic() - self.swapping["since"] > self.missing_timeout_s > 0:
            role = self.swapping["role"]
            self._finish(SimulationError(role, self.swapping["tick"], self.keys.ctl(f"takeover/{role}"),
                                         f"the swap did not complete within {self.missing_timeout_s:g} s "
                                         f"(phase: {self.swapping['phase']})"))
            return
        missing = self.missing()
        if any(self.alive_instances.get(role) for role in missing):
            self._roll_call()
        if missing and self.missing_since is not None:
            if time.monotonic() - self.missing_since > self.missing_timeout_s:
                tick = self.grant.tick if self.grant else None
                what = "never showed up" if not self.started else "vanished and did not come back"
                self._finish(SimulationError(missing[0], tick, self.keys.alive_of_role(missing[0]),
                                             f"required role {what} within {self.missing_timeout_s:g} s "
                                             f"(missing: {', '.join(missing)})"))
                return
        elif self.grant is not None and self.started:
            self._regrant_armed = not self._regrant_armed
            if not self._regrant_armed:  # every second watchdog round: re-send the open grant
                self._publish_grant()
            stalled_s = time.monotonic() - self.last_progress
            if stalled_s > STALL_REPORT_S and self.swapping is None:
                waiting = [r for r in self.grant.due if r not in self.done]
                log.warning("tick %d open for %.0f s, waiting for done of %s", self.grant.tick, stalled_s,
                            ", ".join(waiting) or "nobody")
                self.last_progress = time.monotonic()
        self._arm_watchdog()

    # -- the clock ----------------------------------------------------------------------------------------------
    def _on_done(self, keyexpr: str, payload: bytes) -> None:
        role = self.keys.last_segment(keyexpr)
        started = time.perf_counter()
        try:
            done = Done.decode(bytes(payload))
        except CodecError:
            self.dropped += 1
            return
        finally:
            self.times.add("codec", started)
        if done.role != role:
            self.dropped += 1
            return
        if done.checkpoint or done.checkpoint_since is not None:
            self._keep_checkpoint(role, done)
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
        swap = self.swapping
        if swap and swap["role"] == role:
            if hello.extra.get("nonce") != swap["nonce"] or swap["phase"] != "handing over":
                return
            self.hello[role] = hello
            self.wakes_on[role] = hello.wakes_on
            self.instances[role] = hello.extra.get("instance", "")
            self._welcome(role, self.instances[role])
            self._swap_done()
            return
        instance = hello.extra.get("instance", "")
        holder = self.instances.get(role)
        if holder is not None and holder != instance and role in self.hello:
            log.error("role %r: instance %s asked to join at %s but instance %s holds the role; it waits "
                      "(use `simrob swap` to replace a role)", role, instance[:8], self.keys.prefix, holder[:8])
            self._welcome(role, holder)
            return
        if role in self.vanished:
            self.vanished.discard(role)
            self._fault(role, "back", resumed_after=hello.extra.get("resumed_at", -1))
        self.instances[role] = instance
        self._welcome(role, instance)
        self.hello[role] = hello
        if role not in self.next_due or not self.started:
            self.next_due[role] = hello.next
        self.wakes_on[role] = hello.wakes_on
        self._all_present()

    def _all_present(self) -> None:
        """Once every required role is alive and has said hello (and the waiting swap requests are known):
        start the run, or resume it."""
        if self.missing() or self.finished or not self.swaps_asked:
            return
        self.missing_since = None
        if not self.started:
            self.started = True
            self._grant_next(prev=-1, manifest={})
        elif self.grant is not None and self.swapping is None:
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
        started = time.perf_counter()
        self.fingerprint = fold(self.fingerprint, grant.tick, digests)
        self.times.add("codec", started)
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
        wanted += [t for t in self.injections if prev < t < self.end_tick]
        recorder = [RECORDER] if RECORDER in self.required and prev >= 0 else []
        tick = min(wanted) if wanted else None
        swap = self._due_swap(tick) if tick is not None and self.swapping is None else None
        if swap is not None:
            self.grant = Grant(tick, tick * self.dt_ns, (), prev, manifest, dict(self.latest),
                               self.fingerprint)  # not published: kept so the swap can resume from here
            self._begin_swap(swap, tick)
            return
        if tick is not None:
            events = self._take_injections(tick) if DIRECTOR in self.required else []
            due = sorted({r for r, t in self.next_due.items() if t == tick} | set(recorder)
                         | ({DIRECTOR} if events else set()))
            self.grant = Grant(tick, tick * self.dt_ns, tuple(due), prev, manifest, dict(self.latest),
                               self.fingerprint, inject={DIRECTOR: events} if events else {})
        else:
            for request in self.operator_requests:
                self._refuse_operator(request["nonce"], "the run has ended")
            self.operator_requests = []
            self.grant = Grant(self.end_tick, self.end_tick * self.dt_ns, tuple(recorder), prev, manifest,
                               dict(self.latest), self.fingerprint, final=True)
        self.done = {}
        self.last_progress = time.monotonic()
        self._save()
        if not self.missing():  # a required role is away: the run pauses here until it is back (_all_present)
            self._publish_grant()
        if self.grant.final and not recorder:
            self._finish(None)

    def _publish_grant(self) -> None:
        now = time.perf_counter()
        encoded = self.grant.encode()
        now = self.times.add("codec", now)
        self.transport.put(self.keys.grant, encoded)
        self.times.add("transport", now)
        self.times.grant_seen()
        self.times.done_sent()

    def _finish(self, error: Exception | None) -> None:
        if self.finished:
            return
        self.finished = True
        prev = self.grant.prev if self.grant else -1
        final = Grant(self.end_tick, self.end_tick * self.dt_ns, (), prev, {}, dict(self.latest),
                      self.fingerprint, final=True)
        self.transport.put(self.keys.grant, final.encode())
        if error is None:
            self.grant = final
            self._save()
        summary = RunSummary(
            fingerprint=self.fingerprint.hex(), ticks=self.ticks,
            last_tick=prev, sim_s=self.end_tick * self.dt_s,
            dropped=self.dropped + sum(d for d, _ in self.counters.values()),
            forged=sum(f for _, f in self.counters.values()),
            pauses=self.pauses, steps=dict(sorted(self.steps.items())),
            error=None if error is None else str(error), faults=list(self.faults), times=self.times.as_dict())
        if self.on_finish is not None:
            self.on_finish(summary)
