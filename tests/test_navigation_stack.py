"""The five-role stack (trinity: world, localizer, vital, functional, deliberative, and the director) keeps the
determinism contract: in-process = Zenoh byte for byte, every control role SIGKILLed and restarted mid-run,
an operator goal replayed exactly.

    known start -> localized (tick ~11) -> plan request -> deliberative/plan -> goto + avoid ...
    SIGKILL localizer @60, vital @90, functional @120, deliberative @150 (each restarted): same fingerprint
"""
import os
import signal

import pytest

from bus.codec import Envelope
from bus.inproc import run_scenario
from bus.launcher import LocalStack
from bus.process import run_conductor
from recorder.reader import RunReader
from recorder.replay import replay
from recorder.writer import RunWriter
from scenarios.loader import load_scenario
from tests.conftest import arena_folder

TICKS = 220
KILLS = {60: "localizer", 90: "vital", 120: "functional", 150: "deliberative"}
OPERATOR_GOAL = [0.46, 1.97]   # room1


def _known_start(folder, goals: str | None = None, goal_margin_m: float | None = None):
    """trinity from a known start with 200 particles (it plans within a dozen ticks, so a short run holds
    every control role at work); `goals` replaces the goal list, `goal_margin_m` the functional's margin."""
    path = arena_folder(folder)
    text = path.read_text().replace('particles = 500\ninit = "uniform"', 'particles = 200\ninit = "known"')
    if goal_margin_m is not None:
        text = text.replace("goal_margin_m = 0.02", f"goal_margin_m = {goal_margin_m}")
    if goals is not None:
        start = text.index("goals = [")
        text = text[:start] + f"goals = {goals}" + text[text.index("\n", start):]
    path.write_text(text)
    return load_scenario(path).with_overrides(ticks=TICKS)


@pytest.fixture(scope="module")
def known_start(tmp_path_factory):
    return _known_start(tmp_path_factory.mktemp("nav"))


def _record_in_process(scenario, folder, **kwargs):
    writer = RunWriter(folder / "run.mcap", scenario, "nav", list(scenario.role_names))
    return run_scenario(scenario, sinks=[writer], run_id="nav", **kwargs)


def _values(folder, key: str) -> list:
    return [Envelope.decode(dict(r.writes)[key]).v for r in RunReader(folder, quiet=True).ticks()
            if key in dict(r.writes)]


def test_five_roles_in_process_and_over_zenoh_give_the_same_recording(known_start, tmp_path):
    from bus.launcher import run_zenoh
    first = _record_in_process(known_start, tmp_path / "inproc")
    assert run_scenario(known_start, run_id="nav").fingerprint == first.fingerprint
    plans = _values(tmp_path / "inproc", "deliberative/plan")
    assert plans and plans[0]["status"] == "ok"             # the planner took part
    assert any(c.get("op") == "drive" and c["speed_mps"] > 0 for c in _values(tmp_path / "inproc", "vital/command"))
    over_zenoh = run_zenoh(known_start, tmp_path / "z", "nav", record=True)
    assert over_zenoh.fingerprint == first.fingerprint
    assert (tmp_path / "z" / "run.mcap").read_bytes() == (tmp_path / "inproc" / "run.mcap").read_bytes()


def test_each_control_role_killed_and_restarted_leaves_the_fingerprint_unchanged(known_start, tmp_path):
    expected = run_scenario(known_start, run_id="nav-kill").fingerprint
    stack = LocalStack(known_start, tmp_path, "nav-kill", record=True)
    killed: dict[str, int] = {}

    def on_tick(tick, _grant):
        role = KILLS.get(tick)
        if role is not None and role not in killed:
            process = stack.processes[role]
            os.kill(process.pid, signal.SIGKILL)
            process.wait()
            killed[role] = process.pid
            stack.start_role(role)

    try:
        stack.start_router()
        stack.start_roles()
        summary = run_conductor(known_start, stack.endpoint, stack.run_id, stack.secrets, True, 60.0,
                                on_tick=on_tick)
    finally:
        stack.stop()
    assert sorted(killed) == sorted(KILLS.values())
    assert all(stack.processes[role].pid != pid for role, pid in killed.items())   # each one a new process
    assert summary.error is None and summary.pauses >= 1
    assert summary.fingerprint == expected
    faults = {(e.payload["role"], e.payload["kind"]) for e in RunReader(tmp_path, quiet=True).events()}
    assert {(role, "vanished") for role in KILLS.values()} <= faults


def test_an_operator_goal_is_pursued_recorded_and_replayed_exactly(tmp_path):
    """The only goal of the list is the start: reached at once (the estimate within the whole tolerance); the
    operator's goal at tick 100 is next."""
    scenario = _known_start(tmp_path, goals="[[1.15, 0.70]]", goal_margin_m=0.0)
    event = {"action": "goal", "goal_m": OPERATOR_GOAL}
    run = _record_in_process(scenario, tmp_path / "run", injections=[(100, [event])])
    assert [event] in _values(tmp_path / "run", "director/events")
    requests = [r for r in _values(tmp_path / "run", "functional/plan_request")]
    assert [list(r["goal_m"]) for r in requests][-1] == OPERATOR_GOAL and len(requests) == 2
    again = replay(tmp_path / "run")                            # every role live, the director handed it again
    assert again.equal, again.first_divergence
    assert again.fingerprint == run.fingerprint
