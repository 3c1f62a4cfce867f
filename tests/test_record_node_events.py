"""The recorder role and the conductor's announcements: a swap announced on `P/ctl/swapped` may reach the
recorder after a later grant has made it persist the swap's tick (two keys, no order between them); the
event is then written late, once, instead of being lost."""
from bus.codec import encode_value
from bus.conductor import RECORDER
from bus.keys import RunKeys
from bus.messages import Grant
from bus.record_node import RecordNode
from bus.transport import InprocHub

SIM_NS_PER_TICK = 50_000_000


class EventSink:
    """Keeps what a RunWriter would be asked to write."""

    def __init__(self) -> None:
        self.ticks: list[int] = []
        self.events: list[tuple[str, int, int, dict]] = []

    def write_tick(self, tick, sim_ns, grant, writes, fingerprint) -> None:
        self.ticks.append(tick)

    def write_event(self, kind, tick, sim_ns, payload) -> None:
        self.events.append((kind, tick, sim_ns, payload))

    def flush(self) -> None:
        pass

    def close(self, summary) -> None:
        pass


def _grants(transport, keys, ticks) -> None:
    """Grants of `ticks` in order, the first as the run's first grant (no tick before it to persist)."""
    for tick in ticks:
        prev = -1 if tick == ticks[0] else tick - 1
        transport.put(keys.grant, Grant(tick, tick * SIM_NS_PER_TICK, (RECORDER,), prev, {}, {}, bytes(32)).encode())


SWAP = {"role": "alpha", "impl": "rust:counter", "tick": 150}


def _started_recorder():
    """A recorder role on an in-process hub, writing to an EventSink; the hub, keys, sink, and a transport
    to speak as the conductor."""
    hub, keys, sink = InprocHub(), RunKeys("events"), EventSink()
    RecordNode(keys, hub.transport(), [sink], checkpoints=False).start()
    return hub, keys, sink, hub.transport()


def test_a_swap_announced_after_its_tick_was_persisted_is_written_once_at_its_tick():
    hub, keys, sink, conductor = _started_recorder()
    _grants(conductor, keys, [149, 150, 151, 152])   # grant 152 persists tick 151: 150 is already written
    hub.loop.drain()
    assert sink.ticks == [149, 150, 151] and sink.events == []
    for _ in range(2):                        # late, and then once more (an announcement may be re-sent)
        conductor.put(keys.ctl("swapped"), encode_value(SWAP))
        hub.loop.drain()
    assert sink.events == [("swap", 150, 150 * SIM_NS_PER_TICK, SWAP)]


def test_a_swap_announced_before_its_tick_is_written_with_that_tick():
    hub, keys, sink, conductor = _started_recorder()
    _grants(conductor, keys, [149, 150])
    conductor.put(keys.ctl("swapped"), encode_value(SWAP))
    hub.loop.drain()
    assert sink.events == []                  # held until tick 150 is persisted, before its messages
    conductor.put(keys.grant, Grant(151, 151 * SIM_NS_PER_TICK, (RECORDER,), 150, {}, {}, bytes(32)).encode())
    hub.loop.drain()
    assert sink.events == [("swap", 150, 150 * SIM_NS_PER_TICK, SWAP)] and sink.ticks == [149, 150]
