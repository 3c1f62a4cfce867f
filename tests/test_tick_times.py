"""Where each tick's time goes: every component of a run reports its own TickTimes, outside the compared bytes."""
from bus.inproc import run_scenario
from bus.timing import LOG_PREFIX, TickTimes
from recorder.writer import RunWriter
from scenarios.loader import load_scenario

PARTS = ("step_s", "codec_s", "transport_s", "sink_s", "waiting_s")


def test_every_component_reports_its_ticks_and_the_parts_fit_in_its_span(tmp_path):
    scenario = load_scenario("counters").with_overrides(ticks=40)
    writer = RunWriter(tmp_path / "run.mcap", scenario, "times", list(scenario.role_names))
    result = run_scenario(scenario, sinks=[writer], run_id="times")
    plain = run_scenario(scenario, run_id="times")
    assert result.fingerprint == plain.fingerprint  # the counters change nothing a run compares
    assert set(result.times) == set(scenario.role_names) | {"conductor", "recorder"}
    for role in scenario.role_names:
        times = result.times[role]
        assert times["ticks"] == result.summary.steps.get(role, 0)  # the director is due at no tick here
        if times["ticks"]:
            assert times["step_s"] > 0 and times["codec_s"] > 0 and times["sink_s"] == 0
    assert sum(1 for role in scenario.role_names if result.times[role]["ticks"]) >= 2
    assert result.times["recorder"]["sink_s"] > 0 and result.times["recorder"]["step_s"] == 0
    for name, times in result.times.items():
        busy = sum(times[p] for p in PARTS if p != "waiting_s")
        assert all(times[p] >= 0 for p in PARTS), name
        assert busy + times["waiting_s"] >= times["span_s"] - 1e-9, name
        assert times["span_s"] <= result.wall_s, name


def test_a_component_with_no_tick_reports_an_empty_span():
    times = TickTimes().as_dict()
    assert times["ticks"] == 0 and times["span_s"] == 0.0 and times["waiting_s"] == 0.0
    assert LOG_PREFIX.endswith(" ")
