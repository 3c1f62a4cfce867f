"""A role killed with SIGKILL mid-run and started again: the run pauses, resumes, ends unchanged.

    conductor --grant--> alpha (SIGKILL at tick 120, restarted) ... run goes on from its checkpoint
"""
import os
import signal
import threading
import time

import pytest

from bus.acl import OPERATOR
from bus.errors import SimulationError
from bus.inproc import run_scenario
from bus.keys import RunKeys
from bus.launcher import LocalStack, run_zenoh
from bus.process import connect, run_conductor
from scenarios.loader import load_scenario


class AliveWatch:
    """The run's liveliness tokens as the operator sees them: role -> instances present."""

    def __init__(self, stack: LocalStack):
        self.transport = connect(stack.endpoint, OPERATOR, stack.secrets)
        self.present: dict[str, set[str]] = {}
        self.changed = threading.Condition()
        self.transport.watch_alive(RunKeys(stack.run_id).alive_all, self._on_alive)
        self.thread = threading.Thread(target=self.transport.loop.run, daemon=True)
        self.thread.start()

    def _on_alive(self, keyexpr: str, alive: bool) -> None:
        role, instance = keyexpr.split("/")[-2:]
        with self.changed:
            instances = self.present.setdefault(role, set())
            (instances.add if alive else instances.discard)(instance)
            self.changed.notify_all()

    def wait(self, condition, timeout_s: float = 30.0) -> bool:
        """Block until condition(present) holds or timeout_s passes; whether it holds."""
        with self.changed:
            return self.changed.wait_for(lambda: condition(self.present), timeout_s)

    def close(self) -> None:
        self.transport.loop.stop()
        self.thread.join(2)
        self.transport.close()


@pytest.fixture(scope="module")
def counters():
    return load_scenario("counters").with_overrides(ticks=300)


@pytest.mark.parametrize("victim", ["alpha", "gamma", "recorder"])
def test_sigkill_and_restart_resumes_with_the_same_fingerprint(counters, tmp_path, victim):
    expected = run_scenario(counters).fingerprint
    stack = LocalStack(counters, tmp_path, f"kill-{victim}", record=True)
    killed = []

    def on_tick(tick, _grant):
        if tick == 120 and not killed:
            process = stack.processes[victim]
            os.kill(process.pid, signal.SIGKILL)
            process.wait()
            killed.append(time.monotonic())
            stack.start_role(victim)

    try:
        stack.start_router()
        stack.start_roles()
        summary = run_conductor(counters, stack.endpoint, stack.run_id, stack.secrets, True, 30.0,
                                on_tick=on_tick)
    finally:
        stack.stop()
    assert killed, "the victim was never killed"
    assert summary.error is None
    assert summary.pauses >= 1
    assert summary.fingerprint == expected
    assert stack.failed_roles() == {}
    from recorder.reader import RunReader
    reader = RunReader(tmp_path, quiet=True)
    assert [record.tick for record in reader.ticks()] == list(range(300))
    assert reader.fingerprint.hex() == expected


def test_a_role_that_never_shows_up_is_named_after_the_timeout(counters, tmp_path):
    stack = LocalStack(counters, tmp_path, "missing", record=False)
    try:
        stack.start_router()
        for role in counters.role_names:
            if role != "gamma":
                stack.start_role(role)
        started = time.monotonic()
        summary = run_conductor(counters, stack.endpoint, stack.run_id, stack.secrets, False, 2.0)
        waited = time.monotonic() - started
    finally:
        stack.stop()
    assert summary.error is not None and "gamma" in summary.error and "never showed up" in summary.error
    assert waited >= 2.0
    assert all(p.poll() is not None for p in stack.processes.values())


def test_a_control_role_reading_ground_truth_fails_to_start_and_the_run_names_it(tmp_path, write_scenario):
    path = write_scenario("""
        [run]
        name = "broken"
        seed = 1
        dt_s = 0.1
        ticks = 10
        [roles.alpha]
        impl = "scenarios.counters.roles:Counter"
        [roles.localizer]
        impl = "scenarios.counters.roles:Counter"
        reads = ["world/truth"]
    """)
    scenario = load_scenario(path)
    with pytest.raises(SimulationError, match="localizer"):
        run_zenoh(scenario, tmp_path / "run", "broken", record=False, missing_timeout_s=3.0)


def test_roles_started_before_the_conductor_are_found_by_its_roll_call(counters, tmp_path):
    """Start-up order does not matter: the roles say hello again when the conductor calls the roll."""
    stack = LocalStack(counters, tmp_path, "order", record=True)
    try:
        stack.start_router()
        stack.start_roles()
        watch = AliveWatch(stack)
        everyone = [*counters.role_names, "recorder"]
        up = watch.wait(lambda present: all(present.get(r) for r in everyone))  # each has said hello to nobody
        watch.close()
        assert up, f"not every role came up: {watch.present}"
        summary = run_conductor(counters, stack.endpoint, stack.run_id, stack.secrets, True, 20.0)
    finally:
        stack.stop()
    assert summary.error is None
    assert summary.fingerprint == run_scenario(counters).fingerprint


def test_a_second_instance_of_a_role_is_refused_and_the_run_does_not_fork(counters, tmp_path):
    stack = LocalStack(counters.with_overrides(ticks=3000), tmp_path, "twice", record=False)
    intruder, arrived = [], []

    def on_tick(tick, _grant):
        if tick == 50 and not intruder:
            intruder.append(stack._spawn("alpha-again", ["node", "alpha", *stack.common(), "--connect",
                                                         stack.endpoint, "--credentials", str(stack.secrets)]))
            # hold the clock until the intruder is connected (a second alpha instance), so that its hello
            # comes while the run is still going
            arrived.append(watch.wait(lambda present: len(present.get("alpha", ())) == 2))

    try:
        stack.start_router()
        stack.start_roles()
        watch = AliveWatch(stack)
        summary = run_conductor(stack.scenario, stack.endpoint, stack.run_id, stack.secrets, False, 30.0,
                                on_tick=on_tick)
        code = intruder[0].wait(timeout=30)
        watch.close()
    finally:
        stack.stop()
    assert arrived == [True], "the second alpha never connected"
    assert summary.fingerprint == run_scenario(stack.scenario).fingerprint
    assert summary.steps["alpha"] == 3000
    log = (tmp_path / "logs" / "alpha-again.log").read_text()
    assert code == 1 and "already serves this role" in log and stack.endpoint in log
