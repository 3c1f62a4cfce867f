"""One role's runtime: keeps a replica of what the role reads, steps on grants, writes under its own prefix."""
from __future__ import annotations

import struct
import time
import uuid
from dataclasses import replace
from typing import Any


from bus.codec import CodecError, Envelope, decode_value, digest, encode_value, peek_envelope
from bus.errors import SimulationError
from bus.keys import CONTROL_ROLES, GROUND_TRUTH_KEYS, RunKeys, split_key, valid_name
from bus.messages import Done, Grant
from bus.participant import Context, Entry, Participant, Snapshot
from bus.timing import TickTimes
from bus.transport import Transport

HISTORY = 2          # versions kept per key: the one a step may read and the one written in this tick
FETCH_AFTER_S = 0.05  # wait this long for a missing version before asking its owner for it
REFUSED_RETRY_S = 1.0  # a second instance of a role asks again this often whether it may take over


def check_reads(role: str, reads: tuple[str, ...]) -> None:
    """Refuse malformed read keys and ground truth for the control roles."""
    for key in reads:
        try:
            split_key(key)
        except ValueError as exc:
            raise SimulationError(role, None, key, f"{exc}; declare reads as 'role/entry'") from exc
        if role in CONTROL_ROLES and key in GROUND_TRUTH_KEYS:
            raise SimulationError(role, None, key, "a control role may not read the world's ground truth; "
                                                   "use the sensor entries the world publishes")


def takes_state(role: str, key: str, checkpoint: dict[str, Any], impl: str, state_format: str | None) -> bool:
    """Whether this implementation restores the checkpoint's state: yes when both name the same
    `state_format` (or neither does and the implementation is the same); no, starting its own state cold,
    when the checkpoint is another implementation's and one of the two names no format (nothing says the
    layouts agree: a scripted driver handing over to the behaviours); else a SimulationError."""
    theirs, their_impl = checkpoint.get("state_format"), checkpoint.get("impl", impl)
    if theirs == state_format and (theirs is not None or their_impl == impl):
        return True
    if None in (theirs, state_format) and their_impl != impl:
        return False
    raise SimulationError(role, checkpoint.get("tick"), key,
                          f"the checkpoint's state is in format {theirs or '(undeclared)'} (written by {their_impl}), "
                          f"but {impl} reads {state_format or '(undeclared)'}; hand a role only to an implementation "
                          "that declares the same state_format")


def own_checkpoint(replies: list[tuple[str, bytes]], role: str) -> dict[str, Any] | None:
    """The checkpoint of `role` among the replies to a query of P/state/<role> (None: start cold); a reply
    that is not an envelope is a SimulationError (resuming cold would fork the run)."""
    for key, payload in replies:
        try:
            envelope = Envelope.decode(bytes(payload))
        except CodecError as exc:
            raise SimulationError(role, None, key, f"the checkpoint is malformed: {exc}") from exc
        if envelope.owner == role:
            return envelope.v
    return None


class Replica:
    """The last HISTORY envelopes of each key, accepted only from the key's owner; counts what it drops."""

    def __init__(self, keys: RunKeys, decode_values: bool = True):
        """decode_values=False keeps only the bytes (Entry.value is None): the recorder needs no values."""
        self.keys = keys
        self.decode_values = decode_values
        self.versions: dict[str, dict[int, Entry]] = {}
        self.raw: dict[str, dict[int, bytes]] = {}
        self.dropped = 0
        self.forged = 0

    def accept(self, keyexpr: str, payload: bytes) -> str | None:
        """Store a sample; returns its 'role/entry' key when it is new and valid, else None (counted)."""
        key = self.keys.bb_key_of(keyexpr)
        if key is None:
            self.dropped += 1
            return None
        payload = bytes(payload)
        try:
            if self.decode_values:
                envelope = Envelope.decode(payload)
                tick, owner, seq, value = envelope.tick, envelope.owner, envelope.seq, envelope.v
            else:
                (tick, owner, seq), value = peek_envelope(payload), None
        except CodecError:
            self.dropped += 1
            return None
        if owner != split_key(key)[0]:
            self.forged += 1
            return None
        versions = self.versions.setdefault(key, {})
        if seq in versions:
            return None
        versions[seq] = Entry(value, tick, seq)
        self.raw.setdefault(key, {})[seq] = payload
        for old in sorted(versions)[:-HISTORY]:
            del versions[old]
            del self.raw[key][old]
        return key

    def has(self, key: str, seq: int) -> bool:
        return seq in self.versions.get(key, {})

    def entry(self, key: str, seq: int) -> Entry:
        return self.versions[key][seq]

    def payload(self, key: str, seq: int) -> bytes:
        return self.raw[key][seq]


class Fetcher:
    """Asks the owners for versions a grant names that have not arrived (after a restart, or a sample lost
    while a link was down). `missing()` lists them for the grant in hand; `retry()` is called on replies."""

    def __init__(self, keys: RunKeys, transport: Transport, replica: Replica, missing, retry):
        self.keys, self.transport, self.replica = keys, transport, replica
        self.missing, self.retry = missing, retry
        self.armed = False

    def schedule(self) -> None:
        if not self.armed:
            self.armed = True
            self.transport.loop.call_later(FETCH_AFTER_S, self._fetch)

    def _fetch(self) -> None:
        self.armed = False
        keys = self.missing()
        for key in keys:
            self.transport.query(self.keys.bb(key), self._on_fetched)
        if keys:
            self.armed = True
            self.transport.loop.call_later(FETCH_AFTER_S * 4, self._fetch)

    def _on_fetched(self, replies: list[tuple[str, bytes]]) -> None:
        for keyexpr, payload in replies:
            self.replica.accept(keyexpr, payload)
        self.retry()


class Node:
    """Runs one Participant for one role over any Transport (DESIGN §4 step 2, §5, §8 crash recovery)."""

    def __init__(self, participant: Participant, role: str, ctx: Context, keys: RunKeys, transport: Transport,
                 impl: str = "", checkpoints: bool = True, takeover: dict | None = None):
        """takeover: a swap request `{"nonce": str, "at_tick": int | None}` this instance makes to replace
        the running instance of its role; it stays silent until the conductor hands the role over."""
        self.participant, self.role, self.ctx, self.keys, self.transport = participant, role, ctx, keys, transport
        self.impl, self.checkpoints, self.takeover = impl, checkpoints, takeover
        self.reads: tuple[str, ...] = ()
        self.replica = Replica(keys)
        self.seqs: dict[str, int] = {}
        self.own: dict[str, dict[int, bytes]] = {}
        self.pending: Grant | None = None
        self.last_done: Done | None = None  # without its checkpoint (checkpoint_since may name one)
        self.last_sent = b""                 # the bytes of last_done as sent, with its checkpoint
        self.full_sent: tuple[int, tuple] | None = None  # tick and basis of the last full checkpoint sent
        self.fetcher = Fetcher(keys, transport, self.replica,
                               lambda: self._missing(self.pending) if self.pending else [], self._try_step)
        self.finished = False
        self.announced = False
        self.instance = uuid.uuid4().hex  # tells this process from another claiming the same role
        self.welcomed = False
        self.refused: str | None = None
        self.steps = 0
        self.times = TickTimes()

    # -- start-up -------------------------------------------------------------------------------------------
    def start(self) -> None:
        """Set up, subscribe, then look for a checkpoint of this role (a restart resumes from it), then say hello."""
        self.participant.setup(self.ctx)
        self.reads = tuple(self.participant.reads)
        check_reads(self.role, self.reads)
        t = self.transport
        t.subscribe(self.keys.grant, lambda _k, p: self._on_grant(p))
        for key in self.reads:
            t.subscribe(self.keys.bb(key), self._on_sample)
        t.serve(self.keys.bb_of_role(self.role), self._serve_own)
        t.subscribe(self.keys.ctl("roll_call"), lambda _k, _p: self._announce())
        t.subscribe(self.keys.ctl(f"retire/{self.role}"), self._on_retire)
        t.subscribe(self.keys.ctl(f"welcome/{self.role}"), self._on_welcome)
        if self.takeover is not None:
            t.subscribe(self.keys.ctl(f"takeover/{self.role}"), self._on_takeover)
            t.serve(self.keys.ctl(f"swap/{self.role}"), self._serve_swap_request)
            self._ask_to_swap()
        elif self.checkpoints:
            t.query(self.keys.state(self.role), self._on_checkpoint)
        else:
            self._hello()

    # -- hot-swap -------------------------------------------------------------------------------------------
    def _swap_request(self) -> tuple[str, bytes]:
        return self.keys.ctl(f"swap/{self.role}"), encode_value({"impl": self.impl, **self.takeover})

    def _ask_to_swap(self) -> None:
        self.transport.put(*self._swap_request())

    def _serve_swap_request(self, _selector: str) -> list[tuple[str, bytes]]:
        """A conductor starting up asks for the waiting instances' requests before its first grant."""
        return [] if self.announced else [self._swap_request()]

    def _on_retire(self, _keyexpr: str, payload: bytes) -> None:
        """The conductor hands this role to another instance: leave at this tick boundary."""
        try:
            nonce = decode_value(bytes(payload)).get("nonce")
        except (CodecError, AttributeError):
            self.replica.dropped += 1
            return
        if self.takeover is not None and not self.announced:
            return  # a new instance still waiting for its own turn (a role may be swapped again later)
        if self.takeover is None or nonce != self.takeover["nonce"]:
            self.finished = True
            self.transport.withdraw_alive(self.keys.alive(self.role, self.instance))

    def _on_takeover(self, _keyexpr: str, payload: bytes) -> None:
        try:
            nonce = decode_value(bytes(payload)).get("nonce")
        except (CodecError, AttributeError):
            self.replica.dropped += 1
            return
        if nonce == self.takeover["nonce"] and not self.announced:
            self.transport.query(self.keys.state(self.role), self._on_checkpoint)

    def _on_checkpoint(self, replies: list[tuple[str, bytes]]) -> None:
        checkpoint = own_checkpoint(replies, self.role)
        if checkpoint is not None:
            self._restore(checkpoint)
        self._hello()

    def _restore(self, checkpoint: dict[str, Any]) -> None:
        """Resume the runtime's part, and the participant's own state when it is in this one's format."""
        key = self.keys.state(self.role)
        if not isinstance(checkpoint, dict):
            raise SimulationError(self.role, None, key, "the checkpoint is malformed: not a map")
        own_state = takes_state(self.role, key, checkpoint, self.impl, self.participant.state_format)
        try:
            if own_state:
                self.participant.restore(checkpoint["state"])
            rng = dict(checkpoint["rng"])
            rng["ring"] = [int(word) for word in rng["ring"]]
            self.ctx.rng.restore(rng)
            self.seqs = dict(checkpoint["seqs"])
            self.own = {entry: {int(s): bytes(b) for s, b in hist} for entry, hist in checkpoint["own"].items()}
            self.last_sent = bytes(checkpoint["done"])
            self.last_done = Done.decode(self.last_sent)
        except (KeyError, TypeError, ValueError) as exc:  # CodecError is a ValueError
            raise SimulationError(self.role, checkpoint.get("tick"), key,
                                  f"the checkpoint is malformed: {type(exc).__name__}: {exc}") from exc

    def _hello(self) -> None:
        self.transport.declare_alive(self.keys.alive(self.role, self.instance))
        self.announced = True
        self._announce()

    def _announce(self) -> None:
        """Say hello: the first tick wanted (after a restart, the next one) and the wake-on keys. Repeated
        whenever the conductor calls the roll, so start-up order does not matter."""
        if not self.announced:
            if self.takeover is not None:  # a conductor that started after our request: ask again
                self._ask_to_swap()
            return
        if self.full_sent is not None:  # a restarted conductor lost the checkpoint it held: send it in full
            self.last_sent = self._with_full_checkpoint(self.last_done)
            self.transport.put(self.keys.done(self.role), self.last_sent)
        first = self.participant.first_tick() if self.last_done is None else self.last_done.next
        extra = {"resumed_at": -1 if self.last_done is None else self.last_done.tick, "instance": self.instance}
        if self.takeover is not None:
            extra["nonce"] = self.takeover["nonce"]
        hello = Done(self.role, -1, {}, first, tuple(self.participant.wakes_on), impl=self.impl, extra=extra)
        self.transport.put(self.keys.done(self.role), hello.encode())

    # -- serving the owner's history (for restarted readers) --------------------------------------------------
    def _serve_own(self, _selector: str) -> list[tuple[str, bytes]]:
        return [(self.keys.bb(f"{self.role}/{entry}"), payload)
                for entry in sorted(self.own) for _seq, payload in sorted(self.own[entry].items())]

    # -- the clock ------------------------------------------------------------------------------------------------
    def _on_welcome(self, _keyexpr: str, payload: bytes) -> None:
        """The conductor accepted an instance of this role: this one may step, or another one has the role."""
        try:
            holder = decode_value(bytes(payload))["holder"]
            if not isinstance(holder, str):
                raise TypeError("holder must be an instance id")
        except (CodecError, KeyError, TypeError):
            self.replica.dropped += 1
            return
        if holder == self.instance:
            self.welcomed, self.refused = True, None
            if self.pending is not None:
                self._try_step()
        elif not self.welcomed:
            if self.refused is None:  # ask again now and then: the holder may be a process that died
                self.transport.loop.call_later(REFUSED_RETRY_S, self._retry_hello)
            self.refused = holder

    def _retry_hello(self) -> None:
        if self.refused is not None and not self.welcomed and not self.finished:
            self._announce()
            self.transport.loop.call_later(REFUSED_RETRY_S, self._retry_hello)

    def _on_grant(self, payload: bytes) -> None:
        started = time.perf_counter()
        try:
            grant = Grant.decode(bytes(payload))
        except CodecError:
            self.replica.dropped += 1
            return
        finally:
            self.times.add("codec", started)
        if grant.final:
            self.finished = True
            return
        if self.finished or not self.announced or self.role not in grant.due:
            return
        if not self.welcomed:  # until the conductor has accepted this instance, keep the grant for later
            self.pending = grant
            return
        if self.last_done is not None and grant.tick <= self.last_done.tick:
            if grant.tick == self.last_done.tick and self.last_sent:  # our done may have been lost: say it again
                self.transport.put(self.keys.done(self.role), self.last_sent)
            return
        self.times.grant_seen()
        self.pending = grant
        self._try_step()

    def _on_sample(self, keyexpr: str, payload: bytes) -> None:
        started = time.perf_counter()
        accepted = self.replica.accept(keyexpr, payload)
        self.times.add("codec", started)
        if accepted is not None and self.pending is not None:
            self._try_step()

    def _missing(self, grant: Grant) -> list[str]:
        return [k for k in self.reads if k in grant.latest and not self.replica.has(k, grant.latest[k])]

    def _try_step(self) -> None:
        grant = self.pending
        if grant is None or not self.welcomed:
            return
        if self._missing(grant):
            self.fetcher.schedule()
            return
        self.pending = None
        self._step(grant)

    def _snapshot(self, grant: Grant) -> Snapshot:
        entries = {k: self.replica.entry(k, grant.latest[k]) for k in self.reads if k in grant.latest}
        return Snapshot(self.role, grant.tick, frozenset(self.reads), entries, tuple(grant.inject.get(self.role, ())))

    def _step(self, grant: Grant) -> None:
        tick, times = grant.tick, self.times
        now = time.perf_counter()
        outputs = self.participant.step(tick, self._snapshot(grant))
        now = times.add("step", now)
        if not isinstance(outputs, dict):
            raise SimulationError(self.role, tick, None, f"step returned {type(outputs).__name__}, not a dict")
        writes: dict[str, tuple[int, bytes]] = {}
        for entry in sorted(outputs):
            if not isinstance(entry, str) or not valid_name(entry):
                raise SimulationError(self.role, tick, str(entry),
                                      "entry names are lower case letters, digits and '_' (no '/')")
            key = f"{self.role}/{entry}"
            seq = self.seqs.get(entry, 0) + 1
            self.seqs[entry] = seq
            payload = Envelope(tick, self.role, seq, outputs[entry]).encode()
            history = self.own.setdefault(entry, {})
            history[seq] = payload
            for old in sorted(history)[:-HISTORY]:
                del history[old]
            writes[key] = (seq, digest(payload))
            now = times.add("codec", now)
            self.transport.put(self.keys.bb(key), payload)
            now = times.add("transport", now)
        wanted = self.participant.next_tick(tick)
        if wanted is not None and wanted <= tick:
            raise SimulationError(self.role, tick, None, f"next_tick returned {wanted}, which is not after {tick}")
        state = self.participant.state() if self.checkpoints else None
        since = self._unchanged_since(tick, bool(writes), state) if self.checkpoints else None
        done = Done(self.role, tick, writes, wanted, tuple(self.participant.wakes_on),
                    self.replica.dropped, self.replica.forged, self.impl, checkpoint_since=since)
        encoded = self._with_full_checkpoint(done, state) if self.checkpoints and since is None else done.encode()
        self.last_done, self.last_sent = done, encoded
        self.steps += 1
        now = times.add("codec", now)
        self.transport.put(self.keys.done(self.role), encoded)
        times.add("transport", now)
        times.done_sent()

    def _unchanged_since(self, tick: int, wrote: bool, state: Any) -> int | None:
        """The tick of the last full checkpoint this process sent when this step's checkpoint equals it but
        for its tick and done: the step wrote nothing, and neither the role's state nor its random stream
        changed (then the done carries only that tick, ~10x less than an idle role's checkpoint); else None
        (this step's checkpoint goes in full)."""
        rng = self.ctx.rng.packed_state()
        spare = rng["spare"]
        basis = (encode_value(state), rng["ring"].tobytes(),
                 None if spare is None else struct.pack("<d", spare))
        if not wrote and self.full_sent is not None and self.full_sent[1] == basis:
            return self.full_sent[0]
        self.full_sent = (tick, basis)
        return None

    def _with_full_checkpoint(self, done: Done, state: Any = None) -> bytes:
        """The bytes of `done` with its checkpoint in full: everything needed to redo the next tick after a
        crash, as an envelope (the conductor serves it at P/state/<role>); the done is encoded once.
        state: the participant's state() after the step (asked for here when not given)."""
        if done.checkpoint_since is not None:
            done = replace(done, checkpoint_since=None)
        encoded = done.encode()
        checkpoint = {"tick": done.tick, "impl": self.impl, "state_format": self.participant.state_format,
                      "state": self.participant.state() if state is None else state,
                      "rng": self.ctx.rng.packed_state(),
                      "seqs": self.seqs, "done": encoded,
                      "own": {e: [[s, b] for s, b in sorted(h.items())] for e, h in sorted(self.own.items())}}
        return Done.with_checkpoint(encoded, Envelope(done.tick, self.role, done.tick + 1, checkpoint).encode())

    def close(self) -> None:
        self.transport.close()
