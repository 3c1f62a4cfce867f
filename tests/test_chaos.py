"""`simrob chaos`: SIGKILL and restart of every role, the recorder, the conductor and the router, and a
5 s freeze of a role, each at a random tick; every case proves its fault happened (injected at a tick
of the run, a new process or a 5 s stop, the conductor's pause, the fault events in its recording), and
every run ends with the unbroken run's fingerprint and a recording that holds every tick."""
import json

import pytest

from recorder.reader import RunReader
from tests.conftest import mcap_messages, run_cli

ROLES = ["alpha", "beta", "gamma", "delta", "director"]
TICKS = 400


@pytest.fixture(scope="module")
def chaos_rows():
    result = run_cli("chaos", "counters", "--ticks", str(TICKS), "--json", timeout=270)
    rows = {row["fault"]: row for row in json.loads(result.stdout.strip().splitlines()[-1])}
    return result, rows


def test_every_fault_is_survived_with_the_same_fingerprint_and_no_tick_lost(chaos_rows):
    result, rows = chaos_rows
    assert set(rows) == {*(f"kill {r}" for r in ROLES), "kill recorder", "kill conductor", "kill router",
                         "freeze alpha"}
    for row in rows.values():
        assert row["survived"] and row["fingerprint_equal"] and row["ticks_lost"] == 0, row
        assert row["problems"] == [], row
    assert result.returncode == 0


@pytest.mark.parametrize("fault, events", [
    *((f"kill {r}", {f"{r} vanished", f"{r} back"}) for r in ROLES),
    ("kill recorder", {"recorder back"}),                  # its own vanishing happened while it was gone
    ("kill conductor", {"conductor restarted"}),
    ("kill router", {f"{r} back" for r in [*ROLES, "recorder"]}),   # every client cut off, then back
])
def test_each_kill_happened_mid_run_to_a_process_that_was_replaced(chaos_rows, fault, events):
    row = chaos_rows[1][fault]
    assert row["injected"], row
    assert TICKS // 4 <= row["tick"] <= row["injected_tick"] < TICKS - 1, row
    assert row["pid_before"] and row["pid_after"] and row["pid_after"] != row["pid_before"], row
    assert row["pauses"] >= 1, row                         # the conductor waited for the missing part
    assert set(row["events"]) == events, row


def test_the_freeze_stopped_the_process_and_held_the_run_for_5_s(chaos_rows):
    row = chaos_rows[1]["freeze alpha"]
    assert row["injected"] and TICKS // 4 <= row["tick"] <= row["injected_tick"] < TICKS - 1, row
    assert row["stopped"] and row["pid_after"] == row["pid_before"], row
    assert row["pause_s"] >= 4.5, row                      # alpha is due every tick: no grant while frozen
    assert row["events"] == [], row                        # shorter than a session's lease: nobody vanished


def test_a_restart_is_a_fault_event_and_every_other_message_keeps_its_bytes(tmp_path):
    """beta SIGKILLed and restarted at tick 100: the recording holds the two fault events, and apart from
    them the same messages, byte for byte and in the same order, as the unbroken in-process run's."""
    import os
    import signal

    from bus.inproc import run_scenario
    from bus.launcher import LocalStack
    from bus.process import run_conductor
    from recorder.writer import RunWriter
    from scenarios.loader import load_scenario

    scenario = load_scenario("counters").with_overrides(ticks=300)
    unbroken = RunWriter(tmp_path / "inproc" / "run.mcap", scenario, "fault-event", list(scenario.role_names))
    run_scenario(scenario, sinks=[unbroken], run_id="fault-event")
    stack = LocalStack(scenario, tmp_path / "zenoh", "fault-event", record=True)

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
    events = RunReader(tmp_path / "zenoh", quiet=True).events()
    assert [(e.kind, e.payload["role"], e.payload["kind"]) for e in events] == [
        ("fault", "beta", "vanished"), ("fault", "beta", "back")]
    assert all(101 <= e.tick <= 102 for e in events)  # the grant open while beta was away
    restarted = mcap_messages(tmp_path / "zenoh" / "run.mcap")
    expected = mcap_messages(tmp_path / "inproc" / "run.mcap")
    assert [m[0] for m in restarted].count("events/fault") == 2 and len(expected) > 1000
    assert [m for m in restarted if m[0] != "events/fault"] == expected


CONTROL_ROLES = ["localizer", "vital", "functional", "deliberative"]


@pytest.mark.slow
@pytest.mark.timeout(1200)
def test_the_five_role_default_survives_a_kill_of_each_control_role_with_its_fingerprint():
    """`simrob chaos trinity`: each control role SIGKILLed at a random tick and restarted; the run ends with
    the unbroken run's fingerprint, every tick recorded, the kill and the return in the recording."""
    result = run_cli("chaos", "trinity", "--ticks", "200", "--only", *(f"kill {r}" for r in CONTROL_ROLES),
                     "--json", timeout=1100)
    rows = {row["fault"]: row for row in json.loads(result.stdout.strip().splitlines()[-1])}
    assert set(rows) == {f"kill {r}" for r in CONTROL_ROLES}
    for role in CONTROL_ROLES:
        row = rows[f"kill {role}"]
        assert row["injected"] and row["pid_after"] != row["pid_before"], row
        assert row["survived"] and row["fingerprint_equal"] and row["ticks_lost"] == 0 and row["problems"] == [], row
        assert {f"{role} vanished", f"{role} back"} <= set(row["events"]), row
    assert result.returncode == 0
