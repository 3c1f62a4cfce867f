"""Checkpoints that did not change travel as a marker (`checkpoint_since`), and are served in full.

    role --done(checkpoint in full, tick T)--> conductor keeps it
    role --done(checkpoint_since = T, ticks T+1..)--> conductor serves the full one with the later tick and done
    a swap or a restart from such a checkpoint resumes exactly (same fingerprint)
"""
import logging

import pytest

from bus.codec import Envelope, encode_value
from bus.conductor import Conductor
from bus.assembly import make_node
from bus.errors import SimulationError
from bus.inproc import Swap, run_scenario
from bus.keys import RunKeys
from bus.messages import Done
from bus.node import own_checkpoint
from bus.participant import Participant
from bus.transport import InprocHub
from scenarios.loader import load_scenario

IMPL = "tests.test_checkpoint_since:Sometimes"


class Sometimes(Participant):
    """Steps every tick; every third tick it draws a random integer and writes `n` (else nothing changes)."""

    period = 1
    state_format = "tests.sometimes/1"

    def setup(self, ctx) -> None:
        self.rng, self.n = ctx.rng, 0

    def step(self, tick, bb):
        if tick % 3:
            return {}
        self.n += int(self.rng.integers(1, 100)[0])
        return {"n": {"n": self.n}}

    def state(self):
        return {"n": self.n}

    def restore(self, state) -> None:
        self.n = state["n"]


@pytest.fixture()
def scenario(write_scenario):
    path = write_scenario(f"""
        [run]
        name = "sometimes"
        seed = 7
        dt_s = 0.05
        ticks = 40
        [roles.some]
        impl = "{IMPL}"
        [roles.alpha]
        impl = "scenarios.counters.roles:Counter"
        reads = ["some/n"]
        """)
    return load_scenario(path)


def _run_with_checkpoints(scenario):
    """Run in-process with every role checkpointing; at each closed tick compare what the conductor serves
    with the checkpoint the role would have sent in full. Returns (served == full per tick, the dones)."""
    hub, keys = InprocHub(), RunKeys("since")
    summaries, same, dones = [], [], []
    conductor = Conductor(keys, hub.transport(), list(scenario.role_names), scenario.ticks, scenario.dt_s,
                          missing_timeout_s=0.0, on_finish=summaries.append)
    nodes = {role: make_node(scenario, role, keys, hub.transport(), checkpoints=True) for role in scenario.role_names}

    def on_tick(tick, _grant):
        node = nodes["some"]
        full = Done.decode(node._with_full_checkpoint(node.last_done)).checkpoint
        same.append(conductor.checkpoint_of("some") == full)

    conductor.on_tick = on_tick
    def on_done(_key, payload):
        dones.append(Done.decode(payload))
        assert dones[-1].encode() == payload

    hub.transport().subscribe(keys.done("some"), on_done)
    conductor.start()
    for node in nodes.values():
        node.start()
    while not summaries:
        assert hub.loop.drain() > 0 or summaries, "the run stalled"
    assert summaries[0].error is None and conductor.dropped == 0
    return same, [d for d in dones if not d.is_hello]


def test_an_unchanged_checkpoint_travels_as_a_marker_and_is_served_in_full(scenario):
    same, dones = _run_with_checkpoints(scenario)
    assert same and all(same)
    full = [d.tick for d in dones if d.checkpoint]
    marked = [(d.tick, d.checkpoint_since) for d in dones if not d.checkpoint]
    assert full == list(range(0, 40, 3))  # the ticks it wrote (and drew)
    assert marked == [(t, t - t % 3) for t in range(40) if t % 3]
    for done in dones:  # the done encoded once, the checkpoint put in: the same bytes as encoding the whole
        if done.checkpoint:
            assert Envelope.decode(done.checkpoint).encode() == done.checkpoint
    small = max(len(d.encode()) for d in dones if not d.checkpoint)
    assert small < 200 < min(len(d.encode()) for d in dones if d.checkpoint)


def test_a_swap_from_a_marker_keeps_the_fingerprint(scenario):
    base = run_scenario(scenario)
    for at_tick in (20, 22):  # the last done before 20 is a marker (since 18); before 22 one of tick 21
        swapped = run_scenario(scenario, swaps=[Swap("some", IMPL, at_tick)])
        assert swapped.fingerprint == base.fingerprint
        assert [(s["role"], s["tick"]) for s in swapped.swaps] == [("some", at_tick)]


def _conductor():
    hub, keys = InprocHub(), RunKeys("since")
    return Conductor(keys, hub.transport(), ["some"], 10, 0.05), keys


def test_a_marker_without_its_full_checkpoint_is_dropped_and_named(caplog):
    conductor, keys = _conductor()
    with caplog.at_level(logging.ERROR, logger="simrob.conductor"):
        conductor._keep_checkpoint("some", Done("some", 4, {}, 5, checkpoint_since=3))
    assert conductor.dropped == 1 and conductor._serve_checkpoints(keys.state("some")) == []
    assert "'some'" in caplog.text and keys.state("some") in caplog.text


def test_a_malformed_kept_checkpoint_is_not_served_and_a_malformed_reply_is_an_error(caplog):
    conductor, keys = _conductor()
    bad_array = b"\xd4\x01\x00"  # an ndarray extension with a header that is not [dtype, shape]
    header = Envelope(3, "some", 4, 0).encode()[:-1]  # the envelope's fields up to v, then v = the bad array
    conductor._keep_checkpoint("some", Done("some", 3, {}, 4, checkpoint=header + bad_array))
    conductor._keep_checkpoint("some", Done("some", 4, {}, 5, checkpoint_since=3))
    with caplog.at_level(logging.ERROR, logger="simrob.conductor"):
        assert conductor._serve_checkpoints(keys.state("some")) == []
    assert "malformed" in caplog.text and keys.state("some") in caplog.text
    with pytest.raises(SimulationError, match=r"role 'some' on key 'simrob/since/state/some': the checkpoint is "
                                              r"malformed"):
        own_checkpoint([(keys.state("some"), header + bad_array)], "some")


def test_a_checkpoint_missing_a_field_is_an_error_naming_role_and_key(scenario):
    node = make_node(scenario, "some", RunKeys("since"), InprocHub().transport(), checkpoints=True)
    node.participant.setup(node.ctx)
    checkpoint = {"tick": 3, "impl": IMPL, "state_format": "tests.sometimes/1", "state": {"n": 1},
                  "rng": node.ctx.rng.packed_state(), "seqs": {}, "own": {}}  # no "done"
    with pytest.raises(SimulationError, match=r"role 'some' at tick 3 on key 'simrob/since/state/some': the "
                                              r"checkpoint is malformed: KeyError"):
        node._restore(checkpoint)
    assert encode_value(checkpoint)  # the same map is otherwise a valid value

