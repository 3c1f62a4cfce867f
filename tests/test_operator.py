"""The operator's actions during a run: `simrob edit` / `simrob goal` reach the world through the director at
the next tick boundary, are recorded, and replay exactly.

    simrob edit teleport ... --> P/ctl/event --> conductor --grant k, inject--> director --director/events--> world (k+1)
                                                    └──> P/ctl/operator --> recorder: events/operator at tick k
"""
import math
import subprocess
import sys
import time

import numpy as np
import pytest

from bus.codec import Envelope, encode_value
from bus.inproc import run_scenario
from bus.keys import RunKeys
from bus.transport import InprocHub
from recorder.reader import RunReader
from recorder.replay import replay
from scenarios.loader import load_scenario
from tests.conftest import REPO, last_json, run_cli

KIDNAP = [0.45, 2.0, 0.0]  # room1; the scripted tour starts in the corridor at (1.15, 0.68)


def _truth_poses(scenario, **kwargs) -> tuple[dict[int, np.ndarray], str]:
    poses: dict[int, np.ndarray] = {}

    def observe(tick, writes):
        if "world/truth" in writes:
            poses[tick] = np.asarray(writes["world/truth"]["pose"])

    result = run_scenario(scenario, observe, **kwargs)
    return poses, result.fingerprint


def _distance_m(pose, xy) -> float:
    return math.hypot(pose[0] - xy[0], pose[1] - xy[1])


@pytest.fixture(scope="module")
def tour():
    return load_scenario("trinity_tour").with_overrides(ticks=120)


def test_every_world_scenario_has_a_director_for_operator_events(tour):
    assert "director" in tour.role_names


def test_an_injected_teleport_moves_the_robot_the_tick_after_and_is_deterministic(tour):
    event = {"action": "teleport_robot", "pose": KIDNAP}
    poses, fingerprint = _truth_poses(tour, injections=[(60, [event])])
    assert _distance_m(poses[59], KIDNAP) > 1.0
    assert _distance_m(poses[61], KIDNAP) < 0.02      # applied at the world's step of tick 61, then one tick driven
    again, fingerprint_again = _truth_poses(tour, injections=[(60, [event])])
    assert fingerprint_again == fingerprint
    assert _truth_poses(tour)[1] != fingerprint


def test_a_malformed_operator_request_is_refused_with_a_reason_and_the_run_goes_on(tour):
    hub = InprocHub()
    keys = RunKeys("inproc")
    operator = hub.transport()
    answers = []
    operator.subscribe(keys.ctl("operator_refused"), lambda _k, p: answers.append(p))
    bad = encode_value({"nonce": "n1", "events": [{"no_action": 1}]})

    def at_tick(tick, _grant):
        if tick == 10:
            operator.put(keys.ctl("event"), bad)

    result = run_scenario(tour, hub=hub, on_tick=at_tick)
    assert result.ticks == tour.ticks
    assert answers, "no refusal was sent"
    assert b"action" in answers[0]


def _start_run(tmp_path, ticks: int) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "scenarios.cli", "run", "trinity_tour", "--ticks", str(ticks),
                             "--out", str(tmp_path), "--json", "--no-rrd", "--timeout", "120"], cwd=REPO, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _wait_until_ticking(run_dir, process, timeout_s: float = 120.0) -> None:
    """Until the recording has grown by chunks of ticks past its header and attachments: the run is going."""
    deadline = time.monotonic() + timeout_s
    recording = run_dir / "run.mcap"
    opened = None
    while opened is None or recording.stat().st_size < opened + 500_000:
        assert process.poll() is None, process.stderr.read()
        assert time.monotonic() < deadline, "the run did not start"
        if opened is None and recording.is_file() and recording.stat().st_size > 0:
            opened = recording.stat().st_size
        time.sleep(0.1)


def test_simrob_edit_over_zenoh_is_recorded_and_replays_exactly(tmp_path):
    ticks = 1500  # long enough that the run is still going when a loaded machine has started `simrob edit`
    process = _start_run(tmp_path, ticks)
    run_dir = tmp_path / "trinity_tour-s1"
    try:
        _wait_until_ticking(run_dir, process)
        edit = run_cli("edit", "teleport", *map(str, KIDNAP), "--run", "trinity_tour-s1", "--out", str(tmp_path))
        assert edit.returncode == 0, edit.stderr
        tick = last_json(edit.stdout)["tick"]
        out, err = process.communicate(timeout=300)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 0, err
    assert 0 < tick < ticks
    reader = RunReader(run_dir, quiet=True)
    events = [e for e in reader.events() if e.kind == "operator"]
    assert [(e.tick, e.payload["events"]) for e in events] == [(tick, [{"action": "teleport_robot", "pose": KIDNAP}])]
    after = dict(next(r for r in reader.ticks() if r.tick == tick + 1).writes)
    assert _distance_m(Envelope.decode(after["world/truth"]).v["pose"], KIDNAP) < 0.02
    fingerprint = last_json(out)["fingerprint"]
    again = replay(run_dir, live=["director", "world"])  # a live director gets the event again
    assert again.equal, again.first_divergence
    assert again.fingerprint == fingerprint
    played = replay(run_dir, live=["world"])             # the director played from the recording
    assert played.equal, played.first_divergence


def test_simrob_goal_without_a_run_names_what_is_missing(tmp_path):
    result = run_cli("goal", "1.0", "2.0", "--run", "nothing-here", "--out", str(tmp_path))
    assert result.returncode == 2
    assert "no running run 'nothing-here'" in result.stderr
