"""Hot-swap of one role mid-run (DESIGN §8).

    alpha (old process) --retire at tick 150--> leaves;  alpha (new process, `simrob swap`) --takeover-->
    same implementation: fingerprint unchanged; another one: recorded, and replay reproduces it exactly
"""
import time

import pytest

from bus.codec import decode_value, encode_value
from bus.errors import SimulationError
from bus.inproc import Swap, run_scenario
from bus.keys import RunKeys
from bus.launcher import LocalStack
from bus.process import run_conductor
from bus.transport import InprocHub
from recorder.reader import RunReader
from recorder.replay import replay
from scenarios.loader import load_scenario

OTHER = "scenarios.counters.roles:SkewedCounter"


@pytest.fixture(scope="module")
def counters():
    return load_scenario("counters").with_overrides(ticks=300)


def _swap_over_zenoh(scenario, run_dir, run_id, impl):
    """The new instance is up before the run starts (the run is faster than a Python process start-up);
    it asks to take over at tick 150."""
    stack = LocalStack(scenario, run_dir, run_id, record=True)
    try:
        stack.start_router()
        stack.start_roles()
        stack.start_swap("alpha", impl=impl, at_tick=150)
        log = stack.logs / "alpha-swap.log"
        deadline = time.monotonic() + 60
        while "waiting for the conductor" not in (log.read_text() if log.exists() else ""):
            assert time.monotonic() < deadline, "the new instance did not ask to take over"
            time.sleep(0.1)
        summary = run_conductor(scenario, stack.endpoint, run_id, stack.secrets, True, 30.0)
    finally:
        stack.stop()
    assert stack.failed_roles() == {}
    return summary


def test_in_process_swap_to_the_same_implementation_keeps_the_fingerprint(counters):
    base = run_scenario(counters)
    swapped = run_scenario(counters, swaps=[Swap("alpha", "scenarios.counters.roles:Counter", 150)])
    assert swapped.fingerprint == base.fingerprint
    assert [(s["role"], s["tick"]) for s in swapped.swaps] == [("alpha", 150)]


def test_a_waiting_instance_is_asked_for_its_request_before_the_first_grant(counters):
    """An instance that waits before the conductor starts is queried for its request: it is carried out at
    its tick even when the instance's answer to the roll call is lost or late (here it never answers)."""
    hub, keys = InprocHub(), RunKeys("inproc")
    waiting = hub.transport()
    request = {"impl": OTHER, "nonce": "waiting-1", "at_tick": 150}
    waiting.serve(keys.ctl("swap/alpha"), lambda _selector: [(keys.ctl("swap/alpha"), encode_value(request))])
    retired, ticks = [], []
    waiting.subscribe(keys.ctl("retire/alpha"), lambda _key, payload: retired.append((ticks[-1], decode_value(payload))))
    with pytest.raises(SimulationError, match="stalled"):  # retired, and no instance takes the role over
        run_scenario(counters, hub=hub, on_tick=lambda tick, _grant: ticks.append(tick))
    assert retired == [(149, {"nonce": "waiting-1"})]


def test_swap_over_zenoh_same_implementation_fingerprint_unchanged(counters, tmp_path):
    summary = _swap_over_zenoh(counters, tmp_path, "swap-same", None)
    assert summary.error is None
    assert summary.fingerprint == run_scenario(counters).fingerprint
    events = RunReader(tmp_path, quiet=True).events()
    assert [(e.kind, e.tick, e.payload["role"]) for e in events] == [("swap", 150, "alpha")]


def test_swap_to_another_implementation_is_recorded_and_replays_exactly(counters, tmp_path):
    summary = _swap_over_zenoh(counters, tmp_path, "swap-other", OTHER)
    expected = run_scenario(counters, swaps=[Swap("alpha", OTHER, 150)])
    assert summary.fingerprint == expected.fingerprint != run_scenario(counters).fingerprint
    reader = RunReader(tmp_path, quiet=True)
    assert [(e.tick, e.payload["impl"]) for e in reader.events()] == [(150, OTHER)]
    again = replay(tmp_path)
    assert again.equal, again.first_divergence
    assert again.fingerprint == summary.fingerprint
