"""The conductor's scheduling, one small scenario per test (DESIGN §4).

    fast (every tick) --count--> slow (every 3rd tick)
           \\--count--> watcher (only when fast/count or slow/count changed)
    director: publishes [[events]] at their ticks
"""
import pytest

from bus.inproc import run_scenario
from scenarios.loader import load_scenario

COUNTER = "scenarios.counters.roles:Counter"
WATCHER = "scenarios.counters.roles:Watcher"


def steps_by_role(scenario):
    """{role: [ticks it wrote at]} and the list of granted ticks, from an in-process run."""
    seen: dict[str, list[int]] = {}
    granted: list[int] = []

    def observer(tick, writes):
        granted.append(tick)
        for key in writes:
            seen.setdefault(key.split("/")[0], []).append(tick)

    result = run_scenario(scenario, observer=observer)
    return seen, granted, result


def test_periods_and_skipped_ticks(write_scenario):
    path = write_scenario(f"""
        [run]
        name = "periods"
        seed = 3
        dt_s = 0.1
        ticks = 20
        [roles.five]
        impl = "{COUNTER}"
        period = 5
        [roles.seven]
        impl = "{COUNTER}"
        period = 7
        reads = ["five/count"]
    """)
    seen, granted, result = steps_by_role(load_scenario(path))
    assert seen["five"] == [0, 5, 10, 15]
    assert seen["seven"] == [0, 7, 14]
    assert granted == [0, 5, 7, 10, 14, 15]          # empty ticks are skipped
    assert result.ticks == 6
    assert result.sim_s == pytest.approx(2.0)


def test_wake_on_change_runs_the_tick_after_the_write(write_scenario):
    path = write_scenario(f"""
        [run]
        name = "wake"
        seed = 3
        dt_s = 0.1
        ticks = 12
        [roles.slow]
        impl = "{COUNTER}"
        period = 4
        [roles.watcher]
        impl = "{WATCHER}"
        wakes_on = ["slow/count"]
    """)
    seen, granted, _ = steps_by_role(load_scenario(path))
    assert seen["slow"] == [0, 4, 8]
    assert seen["watcher"] == [1, 5, 9]
    assert granted == [0, 1, 4, 5, 8, 9]


def test_events_are_published_by_the_director_at_their_ticks(write_scenario):
    path = write_scenario(f"""
        [run]
        name = "events"
        seed = 3
        dt_s = 0.5
        ticks = 30
        [roles.reader]
        impl = "{WATCHER}"
        wakes_on = ["director/events"]
        [[events]]
        at_tick = 4
        action = "ping"
        [[events]]
        at_s = 10.0
        action = "pong"
        [[events]]
        at_tick = 4
        action = "again"
    """)
    scenario = load_scenario(path)
    assert "director" in scenario.role_names
    published = {}
    run_scenario(scenario, observer=lambda t, w: published.update({t: w["director/events"]})
                 if "director/events" in w else None)
    assert {t: [e["action"] for e in events] for t, events in published.items()} == {4: ["ping", "again"],
                                                                                      20: ["pong"]}


def test_jacobi_a_step_sees_only_earlier_ticks(write_scenario):
    """Two counters reading each other every tick: each sees the other's value of the previous tick."""
    path = write_scenario(f"""
        [run]
        name = "jacobi"
        seed = 9
        dt_s = 0.1
        ticks = 6
        [roles.a]
        impl = "{COUNTER}"
        reads = ["b/count"]
        [roles.b]
        impl = "{COUNTER}"
        reads = ["a/count"]
    """)
    history = []
    run_scenario(load_scenario(path), observer=lambda t, w: history.append(w))
    for tick in range(1, 6):
        a_now, a_before = history[tick]["a/count"], history[tick - 1]["a/count"]
        b_before = history[tick - 1]["b/count"]
        assert a_now["count"] == (a_before["count"] + b_before["count"] + a_now["draw"]) % 1_000_003
