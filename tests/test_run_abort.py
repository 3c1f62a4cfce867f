"""A run over Zenoh whose conductor fails (here its per-tick callback raises, as Ctrl-C would) ends at
once: the error reaches the caller, every process leaves through its own clean-up on SIGTERM instead of
being killed after the stop grace, and the recording of the ticks done so far still reads."""
from __future__ import annotations

import pytest

from bus.launcher import run_zenoh
from recorder.reader import RunReader
from scenarios.loader import load_scenario

FAIL_AT_TICK = 20


class ConductorCallbackFailed(RuntimeError):
    pass


def fail_at(tick: int, _grant) -> None:
    if tick == FAIL_AT_TICK:
        raise ConductorCallbackFailed(f"callback failed at tick {tick}")


def test_a_failed_conductor_stops_every_process_through_its_clean_up(tmp_path):
    scenario = load_scenario("counters").with_overrides(ticks=2_000)
    with pytest.raises(ConductorCallbackFailed):
        run_zenoh(scenario, tmp_path, "abort-test", record=True, on_tick=fail_at)
    logs = {path.stem: path.read_text(errors="replace").splitlines() for path in (tmp_path / "logs").glob("*.log")}
    roles = set(scenario.role_names) | {"recorder"}
    assert roles <= set(logs)
    for name in roles:
        assert logs[name] and logs[name][-1] == "simrob: stopped", (name, logs[name][-5:])
    reader = RunReader(tmp_path, quiet=True)
    assert reader.summary is None                      # the run did not end
    assert reader.last_tick is not None and reader.last_tick < FAIL_AT_TICK + 5
