"""Owner-only writes at the router and in band; garbage on every key is dropped and counted.

    forger (another role's credentials) --put alpha/count--> router --X--> beta, delta
    no credentials --connect--> router: refused
"""
import random
import re
import threading

import pytest
import zenoh

from bus.acl import Credentials, client_config
from bus.codec import Envelope
from bus.inproc import run_scenario
from bus.keys import RunKeys
from bus.launcher import LocalStack
from bus.node import Replica
from bus.process import connect, run_conductor
from bus.transport import InprocHub
from bus.zenoh_transport import ZenohTransport
from scenarios.loader import load_scenario

FORGED_PUTS = 10_000


@pytest.fixture(scope="module")
def counters():
    return load_scenario("counters").with_overrides(ticks=400)


def _forge_during_run(stack: LocalStack, scenario, user: str | None, owner: str) -> tuple[object, list, int]:
    """Run the scenario while `user` floods alpha's key with envelopes claiming `owner`; an operator
    client counts what reaches it. Returns (summary, payloads seen by the watcher, puts made)."""
    keys = RunKeys(stack.run_id)
    watcher = connect(stack.endpoint, "operator", stack.secrets)
    seen: list[bytes] = []
    watcher.subscribe(keys.bb("alpha/count"), lambda _k, p: seen.append(p))
    forger = connect(stack.endpoint, user, stack.secrets)
    made = [0]

    going = threading.Event()

    def flood():
        going.wait(60.0)  # once the run is going, every role has subscribed
        for seq in range(1, FORGED_PUTS + 1):
            forger.put(keys.bb("alpha/count"), Envelope(seq % 400, owner, seq % 400 + 1, {"count": -1}).encode())
            made[0] += 1

    thread = threading.Thread(target=flood)
    thread.start()
    summary = run_conductor(scenario, stack.endpoint, stack.run_id, stack.secrets, False, 30.0,
                            on_tick=lambda tick, _grant: going.set())
    thread.join()
    watcher.loop.drain()
    forger.close()
    watcher.close()
    return summary, seen, made[0]


def test_another_roles_credentials_cannot_put_on_a_roles_keys(counters, tmp_path):
    expected = run_scenario(counters).fingerprint
    stack = LocalStack(counters, tmp_path, "own-1", record=False)
    try:
        stack.start_router()
        stack.start_roles()
        summary, seen, made = _forge_during_run(stack, counters, "beta", "alpha")
    finally:
        stack.stop()
    assert made == FORGED_PUTS
    forged_seen = [p for p in seen if Envelope.decode(p).v["count"] == -1]
    assert forged_seen == []
    assert len(seen) == 400                      # the owner's own writes still reach every reader
    assert summary.fingerprint == expected


def test_a_client_without_credentials_cannot_connect(counters, tmp_path):
    """Refused for its credentials alone: zenoh's error names the endpoint it could not join (it does not
    say why), and the same endpoint, a moment later, takes the right password."""
    stack = LocalStack(counters, tmp_path, "own-2", record=False)
    refused = rf"Unable to connect to any of \[Single\({re.escape(stack.endpoint)}\)\]"
    try:
        stack.start_router()
        with pytest.raises(zenoh.ZError, match=refused):
            ZenohTransport(client_config([stack.endpoint], None, None))
        with pytest.raises(zenoh.ZError, match=refused):
            ZenohTransport(client_config([stack.endpoint], "alpha", "not-the-password"))
        password = Credentials.read(stack.secrets).passwords["alpha"]
        ZenohTransport(client_config([stack.endpoint], "alpha", password)).close()   # the control
    finally:
        stack.stop()


def test_in_band_owner_mismatch_is_dropped_and_counted_without_the_acl(counters, tmp_path):
    """With the router's ACL off, the receivers' own owner check still keeps the run unchanged."""
    expected = run_scenario(counters).fingerprint
    stack = LocalStack(counters, tmp_path, "own-3", record=False, acl=False)
    try:
        stack.start_router()
        stack.start_roles()
        summary, _seen, _made = _forge_during_run(stack, counters, "beta", "beta")
    finally:
        stack.stop()
    assert summary.fingerprint == expected
    assert summary.forged > 0


def test_replica_counts_forged_and_malformed_samples():
    keys = RunKeys("r")
    replica = Replica(keys)
    assert replica.accept(keys.bb("alpha/count"), Envelope(0, "beta", 1, 5).encode()) is None
    assert replica.accept(keys.bb("alpha/count"), b"\x93garbage") is None
    assert replica.accept(keys.bb("alpha/count"), Envelope(0, "alpha", 1, 5).encode()) == "alpha/count"
    assert (replica.forged, replica.dropped) == (1, 1)


def test_fuzzing_every_key_in_process_changes_nothing_and_is_all_counted(counters):
    """Random payloads on every blackboard, clock and state key, every tick: no crash, all counted."""
    expected = run_scenario(counters)
    hub = InprocHub()
    keys = RunKeys("inproc")
    transport = hub.transport()
    rng = random.Random(7)
    targets = [keys.bb(k) for k in ("alpha/count", "beta/count", "gamma/seen", "director/events")]
    targets += [keys.grant, keys.done("alpha"), keys.state("beta")]
    sent = [0]

    def inject(tick, _grant):
        for key in targets:
            for _ in range(3):
                transport.put(key, bytes(rng.getrandbits(8) for _ in range(rng.randrange(0, 40))))
                sent[0] += 1

    fuzzed = run_scenario(counters, hub=hub, on_tick=inject)
    assert sent[0] > 5000
    assert fuzzed.fingerprint == expected.fingerprint
    # Every garbage sample on a key is counted by each of its subscribers: readers of alpha/count
    # (beta, delta), beta/count (alpha, delta, gamma), gamma/seen (alpha), director/events (delta),
    # the grant (all five nodes), done/alpha (the conductor); state/beta has no subscriber (checkpoints
    # travel inside done messages), so nothing reads those.
    per_tick_subscribers = 3 * (2 + 3 + 1 + 1 + 5 + 1 + 0)
    assert fuzzed.dropped + fuzzed.forged == per_tick_subscribers * fuzzed.ticks
    assert expected.dropped == expected.forged == 0


def test_fuzzing_every_key_over_zenoh_changes_nothing_and_is_counted(counters, tmp_path):
    """The same garbage over a Zenoh router (its ACL off, so one client reaches every key): the run ends
    with the in-process fingerprint and the roles count what they received."""
    scenario = counters.with_overrides(ticks=150)
    expected = run_scenario(scenario)
    stack = LocalStack(scenario, tmp_path, "fuzz-zenoh", record=False, acl=False)
    keys = RunKeys(stack.run_id)
    rng = random.Random(7)
    targets = [keys.bb(k) for k in ("alpha/count", "beta/count", "gamma/seen", "director/events")]
    targets += [keys.grant, keys.done("alpha")]
    sent = [0]
    try:
        stack.start_router()
        stack.start_roles()
        fuzzer = connect(stack.endpoint, "operator", stack.secrets)

        def inject(_tick, _grant):
            for key in targets:
                for _ in range(3):
                    fuzzer.put(key, bytes(rng.getrandbits(8) for _ in range(rng.randrange(0, 40))))
                    sent[0] += 1

        summary = run_conductor(scenario, stack.endpoint, stack.run_id, stack.secrets, False, 30.0, on_tick=inject)
        fuzzer.close()
    finally:
        stack.stop()
    assert summary.error is None and sent[0] == 3 * len(targets) * scenario.ticks
    assert summary.fingerprint == expected.fingerprint
    # readers of the four entries and the grant's five nodes count each sample; the last ticks' garbage
    # can land after a role's final done, so at least nine tenths of it must be counted
    counted = summary.dropped + summary.forged
    assert 0.9 * 3 * (2 + 3 + 1 + 1 + 5 + 1) * scenario.ticks <= counted <= 3 * 13 * scenario.ticks
