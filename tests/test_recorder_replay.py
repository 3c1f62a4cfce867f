"""Replay: record A, then re-run A with every role live, with each role alone live, and with a changed role.

    walker (every tick) --pose--> sensor (every 2nd tick) --reading--> filter (woken by sensor/reading)
    director publishes [[events]]; recorder persists every tick to run.mcap

    record(A) == record(A) byte for byte; replay(A).fingerprint == A.fingerprint for any live set;
    a filter that drifts from tick 30 on is caught at the first filter step >= 30 on filter/estimate.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

import bus.inproc as bus_inproc
from bus.participant import Participant
from recorder.errors import RecordingError
from recorder.reader import RunReader
from recorder.replay import max_abs_difference, replay
from recorder.writer import RunWriter
from scenarios.loader import load_scenario

TOML = """\
[run]
name = "replay-check"
seed = 11
dt_s = 0.1
ticks = 60

[roles.walker]
impl = "{module}:Walker"

[roles.sensor]
impl = "{module}:Sensor"
period = 2

[roles.filter]
impl = "{module}:Filter"

[[events]]
at_tick = 20
action = "note"
text = "a third of the way"
"""


class Walker(Participant):
    """A random walk: pose {x_m, y_m} and a heading array, every tick."""

    period = 1

    def setup(self, ctx) -> None:
        self.rng, self.x_m, self.y_m = ctx.rng, 0.0, 0.0

    def step(self, tick: int, bb) -> dict[str, Any]:
        self.x_m += self.rng.normal(0.0, 0.1)
        self.y_m += self.rng.uniform() - 0.5
        return {"pose": {"x_m": self.x_m, "y_m": self.y_m}, "heading": self.rng.uniform_array(3)}


class Sensor(Participant):
    """Every second tick: a noisy reading of the walker's pose, an array (2,)."""

    period = 2
    reads = ("walker/pose",)

    def setup(self, ctx) -> None:
        self.rng = ctx.rng

    def step(self, tick: int, bb) -> dict[str, Any]:
        pose = bb.get("walker/pose", {"x_m": 0.0, "y_m": 0.0})
        noise = self.rng.normal_array(2, 0.0, 0.05)
        return {"reading": np.array([pose["x_m"], pose["y_m"]]) + noise}


class Filter(Participant):
    """Woken by each new reading: a running mean of readings, {"mean": (2,), "count": int}."""

    period = None
    reads = ("sensor/reading",)
    wakes_on = ("sensor/reading",)

    def setup(self, ctx) -> None:
        self.total, self.count = np.zeros(2), 0

    def step(self, tick: int, bb) -> dict[str, Any]:
        self.total = self.total + bb["sensor/reading"]
        self.count += 1
        return {"estimate": {"mean": self.total / self.count, "count": self.count}}


class DriftingFilter(Filter):
    """The filter with a bug that appears at tick 30: its mean drifts by 1 mm."""

    def step(self, tick: int, bb) -> dict[str, Any]:
        out = super().step(tick, bb)
        if tick >= 30:
            out["estimate"]["mean"] = out["estimate"]["mean"] + 0.001
        return out


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    folder = tmp_path_factory.mktemp("replay")
    (folder / "scenario.toml").write_text(TOML.format(module=__name__), encoding="utf-8")
    scenario = load_scenario(folder / "scenario.toml")
    paths = []
    for name in ("a", "b"):
        writer = RunWriter(folder / name / "run.mcap", scenario, "replay-check", list(scenario.role_names))
        result = bus_inproc.run_scenario(scenario, sinks=[writer], run_id="replay-check")
        paths.append(folder / name)
    return paths, result


def test_two_recordings_are_byte_identical(recording):
    (a, b), result = recording
    assert (a / "run.mcap").read_bytes() == (b / "run.mcap").read_bytes()
    reader = RunReader(a)
    assert reader.fingerprint.hex() == result.fingerprint
    assert reader.channels()["director/events"] >= 1 and reader.complete


def test_replay_with_every_role_live_reproduces_the_fingerprint(recording):
    (a, _), result = recording
    replayed = replay(a)
    assert replayed.equal and replayed.first_divergence is None
    assert replayed.fingerprint == result.fingerprint and replayed.played == ()
    assert replayed.ticks == result.ticks


@pytest.mark.parametrize("role", ["walker", "sensor", "filter", "director"])
def test_replay_with_one_role_live_reproduces_the_fingerprint(recording, role):
    (a, _), result = recording
    replayed = replay(a, live=[role])
    assert replayed.live == (role,) and role not in replayed.played
    assert replayed.equal, replayed.first_divergence
    assert replayed.fingerprint == result.fingerprint


def test_replay_until_a_tick_stops_there(recording):
    (a, _), _ = recording
    replayed = replay(a, live=["filter"], until=25)
    reader = RunReader(a)
    assert replayed.equal and replayed.last_tick == 25
    assert replayed.fingerprint == reader.fingerprint_at(25).hex() != reader.fingerprint.hex()


def test_a_changed_role_is_caught_at_the_right_tick_and_key(recording):
    (a, _), _ = recording
    replayed = replay(a, live=["filter"], impl_overrides={"filter": f"{__name__}:DriftingFilter"})
    assert not replayed.equal
    divergence = replayed.first_divergence
    assert (divergence.tick, divergence.key, divergence.role) == (31, "filter/estimate", "filter")
    assert replayed.differing == {"filter/estimate": 15}  # woken at ticks 1, 3, ..., 59: 31..59 drift
    assert replayed.max_abs_difference["filter/estimate"] == pytest.approx(0.001)
    assert replayed.max_abs_difference["filter/estimate.mean"] == pytest.approx(0.001)
    assert replayed.max_abs_difference["filter/estimate.count"] == 0.0


def test_bad_replay_requests_are_errors(recording):
    (a, _), _ = recording
    with pytest.raises(RecordingError, match="no role 'radar'"):
        replay(a, live=["radar"])
    with pytest.raises(RecordingError, match="not live"):
        replay(a, live=["walker"], impl_overrides={"filter": f"{__name__}:DriftingFilter"})


def test_max_abs_difference():
    assert max_abs_difference({"a": np.array([1.0, 2.0])}, {"a": np.array([1.0, 2.5])}) == 0.5
    assert max_abs_difference([1, "x"], [3, "x"]) == 2.0
    assert max_abs_difference({"a": 1}, {"b": 1}) is None
    assert max_abs_difference(np.zeros(2), np.zeros(3)) is None
    assert max_abs_difference({"theta_rad": 3.1}, {"theta_rad": -3.1}) == pytest.approx(2 * np.pi - 6.2)
    assert max_abs_difference({"x_m": 3.1}, {"x_m": -3.1}) == pytest.approx(6.2)


def test_replay_and_inspect_commands_report_and_exit(recording, capsys):
    import json

    from recorder.cli_support import inspect_main, replay_main

    (a, _), result = recording
    assert replay_main([str(a), "--live", "filter", "--json"]) == 0
    last = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert last["equal"] and last["fingerprint"] == result.fingerprint and last["exit"] == 0
    code = replay_main([str(a), "--live", "filter", "--impl", f"{__name__}:DriftingFilter"])
    out = capsys.readouterr().out
    assert code == 1 and "DIVERGED at tick 31, key filter/estimate, role filter" in out
    assert replay_main([str(a), "--live", "radar"]) == 2
    assert replay_main([str(a), "--impl", "x:Y"]) == 2  # which role? ambiguous without one --live
    capsys.readouterr()
    assert inspect_main([str(a), "--json"]) == 0
    info = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert info["scenario"] == "replay-check" and info["seed"] == 11 and info["ticks"] == result.ticks
    assert info["channels"]["filter/estimate"] == 30 and info["fingerprint"] == result.fingerprint
    assert inspect_main([str(a / "missing.mcap")]) == 2


@pytest.fixture(scope="module")
def counters(tmp_path_factory):
    scenario = load_scenario("counters")
    folder = tmp_path_factory.mktemp("counters")
    writer = RunWriter(folder / "run.mcap", scenario, "counters-1", list(scenario.role_names))
    return folder, bus_inproc.run_scenario(scenario, sinks=[writer], run_id="counters-1"), scenario


@pytest.mark.parametrize("live", [None, "alpha", "beta", "gamma", "delta", "director"])
def test_the_shipped_counters_replay_with_any_role_live(counters, live):
    folder, result, scenario = counters
    assert RunReader(folder).metadata["scenario_source"] == "counters/scenario.toml"
    replayed = replay(folder, live=None if live is None else [live])
    assert replayed.equal, replayed.first_divergence
    assert replayed.fingerprint == result.fingerprint and replayed.warnings == ()


def test_a_recording_with_another_seed_replays_with_that_seed(tmp_path):
    scenario = load_scenario("counters").with_overrides(seed=99, ticks=80)
    writer = RunWriter(tmp_path / "run.mcap", scenario, "counters-99", list(scenario.role_names))
    result = bus_inproc.run_scenario(scenario, sinks=[writer], run_id="counters-99")
    replayed = replay(tmp_path, live=["alpha", "gamma"])
    assert replayed.equal and replayed.fingerprint == result.fingerprint and replayed.last_tick == 79


def test_trinity_replays_with_the_world_live_against_the_recorded_driver(tmp_path):
    scenario = load_scenario("trinity").with_overrides(ticks=120)
    writer = RunWriter(tmp_path / "run.mcap", scenario, "trinity-check", list(scenario.role_names))
    result = bus_inproc.run_scenario(scenario, sinks=[writer], run_id="trinity-check")
    for live in (["world"], [r for r in scenario.role_names if r != "world"]):
        replayed = replay(tmp_path, live=live)
        assert replayed.equal, (live, replayed.first_divergence)
        assert replayed.fingerprint == result.fingerprint


def test_a_recording_of_another_scenario_version_is_reported_before_replaying(counters, tmp_path, monkeypatch):
    import shutil

    import recorder.replay as replay_module

    folder, _, scenario = counters
    copy = tmp_path / "scenarios"
    shutil.copytree(scenario.directory, copy / "counters")
    (copy / "counters" / "scenario.toml").write_text(scenario.path.read_text() + "\n# edited\n")
    monkeypatch.setattr(replay_module, "SCENARIOS_DIR", copy)
    monkeypatch.setattr(replay_module, "package_versions", lambda: {**RunReader(folder).metadata["versions"],
                                                                    "numpy": "0.0"})
    notes = replay_module.environment_changes(RunReader(folder))
    assert any("another version of scenario counters/scenario.toml (scenario.toml differ" in n for n in notes)
    assert any("numpy" in n and "0.0" in n for n in notes)
    replayed = replay(folder, live=["beta"])
    assert replayed.equal and len(replayed.warnings) == 2  # the recorded version is what replays


def test_a_localizer_replays_against_a_recorded_sensor_stream(tmp_path):
    """trinity with a localizer: the localizer alone live reproduces the run; another localizer
    implementation against the same recorded stream is reported from its first estimate on."""
    import shutil

    from scenarios.loader import SCENARIOS_DIR
    folder = tmp_path / "scenario"
    shutil.copytree(SCENARIOS_DIR / "trinity", folder)
    toml = folder / "scenario.toml"
    toml.write_text(toml.read_text().replace("particles = 500", "particles = 100"))  # trinity has a localizer
    scenario = load_scenario(toml).with_overrides(ticks=40)
    writer = RunWriter(tmp_path / "run" / "run.mcap", scenario, "trinity-localizer", list(scenario.role_names))
    headings = {"thesis": {}, "amcl": {}}

    def heading_of(name):
        return lambda tick, writes: headings[name].__setitem__(tick, writes["localizer/estimate"]["theta_rad"]) \
            if "localizer/estimate" in writes else None

    result = bus_inproc.run_scenario(scenario, sinks=[writer], run_id="trinity-localizer",
                                     observer=heading_of("thesis"))
    # the same run with AMCL live (the scripted tour never reads the estimate, so the world is the same)
    bus_inproc.run_scenario(scenario, observer=heading_of("amcl"),
                            impl_overrides={"localizer": "localizer.participant:AmclLocalizer"})
    same = replay(tmp_path / "run", live=["localizer"])
    assert same.equal and same.fingerprint == result.fingerprint and "world" in same.played
    other = replay(tmp_path / "run", live=["localizer"],
                   impl_overrides={"localizer": "localizer.participant:AmclLocalizer"})
    assert not other.equal
    assert (other.first_divergence.key, other.first_divergence.role) == ("localizer/estimate", "localizer")
    assert set(other.differing) <= {k for k in RunReader(tmp_path / "run").channels() if k.startswith("localizer/")}
    largest = max(abs(math.remainder(headings["amcl"][t] - headings["thesis"][t], math.tau)) for t in headings["amcl"])
    assert largest > 0.01 and other.max_abs_difference["localizer/estimate.theta_rad"] == pytest.approx(largest)
