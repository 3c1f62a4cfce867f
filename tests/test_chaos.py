"""`simrob chaos`: SIGKILL and restart of every role, the recorder, the conductor and the router, and a
5 s freeze of a role, each at a random tick; every run ends with the unbroken run's fingerprint and a
recording that holds every tick."""
import json

from recorder.reader import RunReader
from tests.conftest import run_cli


def test_every_fault_is_survived_with_the_same_fingerprint_and_no_tick_lost():
    result = run_cli("chaos", "counters", "--ticks", "400", "--json", timeout=600)
    rows = json.loads(result.stdout.strip().splitlines()[-1])
    faults = {row["fault"] for row in rows}
    assert {"kill alpha", "kill recorder", "kill conductor", "kill router", "freeze alpha"} <= faults
    for row in rows:
        assert row["survived"] and row["fingerprint_equal"] and row["ticks_lost"] == 0, row
    assert result.returncode == 0


def test_a_restart_is_a_fault_event_in_the_recording(tmp_path):
    import os
    import signal

    from bus.launcher import LocalStack
    from bus.process import run_conductor
    from scenarios.loader import load_scenario

    scenario = load_scenario("counters").with_overrides(ticks=300)
    stack = LocalStack(scenario, tmp_path, "fault-event", record=True)

    def on_tick(tick, _grant):
        if tick == 100:
            os.kill(stack.processes["beta"].pid, signal.SIGKILL)
            stack.processes["beta"].wait()
            stack.start_role("beta")

    try:
        stack.start_router()
        stack.start_roles()
        summary = run_conductor(scenario, stack.endpoint, stack.run_id, stack.secrets, True, 30.0, on_tick=on_tick)
    finally:
        stack.stop()
    kinds = [(f["role"], f["kind"]) for f in summary.faults]
    assert kinds == [("beta", "vanished"), ("beta", "back")]
    events = RunReader(tmp_path, quiet=True).events()
    assert [(e.kind, e.payload["role"], e.payload["kind"]) for e in events] == [
        ("fault", "beta", "vanished"), ("fault", "beta", "back")]
    assert all(101 <= e.tick <= 102 for e in events)  # the grant open while beta was away
