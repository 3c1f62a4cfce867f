"""Rerun views: a recording becomes run.rrd with no viewer and no network, readable by the `rerun` command.

    run.mcap --rrd_from_recording--> run.rrd --`rerun rrd verify` / `rerun rrd print`--> entity paths
"""
from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from recorder import synthetic
from recorder.rerun_view import probability_colors, rrd_from_recording
from recorder.writer import RunWriter
from scenarios.loader import SCENARIOS_DIR, load_scenario

RERUN = Path(sys.executable).parent / "rerun"
TOML = """\
[run]
name = "view"
seed = 3
dt_s = 0.05
ticks = 30

[roles.world]
impl = "bus.participant:Participant"

[roles.localizer]
impl = "bus.participant:Participant"

[world]
plan = "plan.dxf"
wall_height_m = 0.33
wall_thickness_m = 0.02

[maps]
plan = "plan.dxf"
regions = "regions.dxf"

[robot]
kind = "differential"
length_m = 0.08
width_m = 0.06
height_m = 0.06
wheel_radius_m = 0.01
axle_m = 0.05
start_pose = [1.15, 0.68, 1.5707963267948966]

[sensors]
ring = 16
"""


@pytest.fixture(scope="module")
def rrd(tmp_path_factory):
    folder = tmp_path_factory.mktemp("view")
    for name in ("plan.dxf", "regions.dxf"):
        shutil.copy(SCENARIOS_DIR / "trinity" / name, folder / name)
    (folder / "scenario.toml").write_text(TOML, encoding="utf-8")
    scenario = load_scenario(folder / "scenario.toml")
    writer = RunWriter(folder / "run" / "run.mcap", scenario, "view", list(scenario.role_names))
    for item in synthetic.ticks(30, particles=100, rays=16):
        writer.write_tick(item.tick, item.sim_ns, item.grant, item.writes, item.fingerprint)
        writer.flush()
    writer.write_event("fault", 7, 350_000_000, {"role": "localizer", "problem": "restarted"})
    writer.close({"ticks": 30})
    return rrd_from_recording(folder / "run")


def run_rerun(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(RERUN), *args], capture_output=True, text=True, timeout=120)


def test_rrd_is_written_beside_the_recording_and_verifies(rrd):
    assert rrd.name == "run.rrd" and rrd.parent.name == "run" and rrd.stat().st_size > 0
    verified = run_rerun("rrd", "verify", str(rrd))
    assert verified.returncode == 0, verified.stderr


def test_rrd_holds_maps_poses_particles_rays_and_metrics(rrd):
    printed = run_rerun("rrd", "print", str(rrd))
    assert printed.returncode == 0, printed.stderr
    assert "/world/mesh" in printed.stdout
    for path in ("/world/robot/footprint", "/world/map/walls", "/world/map/regions", "/world/robot/truth", "/world/robot/estimate",
                 "/world/localizer/particles", "/world/rays/world/ranges", "/metrics/error_m",
                 "/metrics/probability", "/metrics/dispersion_m", "/status/events/fault"):
        assert path in printed.stdout, path
    assert "/status/notes" not in printed.stdout  # nothing had to be left out


def test_particle_colours_run_from_blue_to_red():
    colors = probability_colors(np.array([0.1, 0.5, 0.9]))
    assert colors[0].tolist() == [0, 40, 255] and colors[2].tolist() == [255, 40, 0]
    assert colors[1, 0] == 127


def test_a_run_can_log_to_an_rrd_as_it_goes(tmp_path):
    from recorder.rerun_view import RerunSink

    scenario = synthetic.write_scenario(tmp_path / "scenario")
    sink = RerunSink(scenario, "live", spawn=False, rrd=tmp_path / "live.rrd")
    for item in synthetic.ticks(10, particles=20):
        sink.write_tick(item.tick, item.sim_ns, item.grant, item.writes, item.fingerprint)
        sink.flush()
    sink.close({"ticks": 10})
    printed = run_rerun("rrd", "print", str(tmp_path / "live.rrd"))
    assert printed.returncode == 0, printed.stderr
    assert "/world/localizer/particles" in printed.stdout and "/metrics/probability" in printed.stdout
