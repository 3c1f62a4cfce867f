"""Start-up of a distributed run: a role's process loads the scenario checking only its own role, and does
not import the heavy libraries (trimesh and Embree, ezdxf, scipy, matplotlib, Rerun, libtcod, YAML and PIL)
its role does not use."""
from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pytest

from bus.errors import ScenarioError
from scenarios.loader import load_scenario
from tests.dispatch import REPO

HEAVY = ("trimesh", "embreex", "ezdxf", "scipy", "matplotlib", "rerun", "tcod", "yaml", "PIL")
PROBE = r"""
import json, sys
from scenarios.loader import load_scenario
from bus.assembly import make_participant
scenario = load_scenario("trinity", (sys.argv[1],))
participant, ctx = make_participant(scenario, scenario.role(sys.argv[1]))
participant.setup(ctx)
print(json.dumps(sorted({m.split(".")[0] for m in sys.modules} & set(sys.argv[2:]))))
"""


def heavy_modules_of(role: str) -> list[str]:
    done = subprocess.run([sys.executable, "-c", PROBE, role, *HEAVY], capture_output=True, text=True,
                          timeout=240, cwd=REPO)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_a_role_process_imports_only_what_its_role_needs():
    assert heavy_modules_of("vital") == []
    assert heavy_modules_of("director") == []
    assert "trimesh" not in heavy_modules_of("localizer")
    assert "trimesh" in heavy_modules_of("world")          # the probe sees an import when there is one


def test_a_process_for_one_role_checks_only_that_role(tmp_path):
    folder = tmp_path / "trinity"
    shutil.copytree(REPO / "scenarios" / "trinity", folder)
    toml = folder / "scenario.toml"
    toml.write_text(toml.read_text().replace('[world]\nplan = "plan.dxf"', '[world]\nplan = "missing.dxf"'))
    with pytest.raises(ScenarioError) as caught:
        load_scenario(toml)
    assert caught.value.field.startswith("world.plan")
    assert load_scenario(toml, ("vital", "localizer")).role("world").impl == "world.participant:World"
    with pytest.raises(ScenarioError):
        load_scenario(toml, ("world",))


def test_the_command_line_of_a_role_process_imports_no_plotting_library():
    probe = ("import json, sys, scenarios.cli as cli; cli.build_parser().parse_args(['node', 'vital', '--scenario', 'trinity', '--connect', 'tcp/127.0.0.1:7447']); "
             "print(json.dumps(sorted({m.split('.')[0] for m in sys.modules} & set(sys.argv[1:]))))")
    done = subprocess.run([sys.executable, "-c", probe, *HEAVY], capture_output=True, text=True, timeout=240,
                          cwd=REPO)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout.strip().splitlines()[-1]) == []


def test_a_zenoh_run_checks_its_roles_while_the_processes_start_and_stops_them_on_bad_input(tmp_path):
    """Each role's process checks its own role as it starts (the launcher does not check them again); a
    failed check is still a ScenarioError of `simrob run` (exit 2, naming the field and the process's log)
    and leaves no router listening."""
    from bus.process import wait_for_port
    folder = tmp_path / "trinity"
    shutil.copytree(REPO / "scenarios" / "trinity", folder)
    toml = folder / "scenario.toml"
    toml.write_text(toml.read_text().replace('[world]\nplan = "plan.dxf"', '[world]\nplan = "missing.dxf"'))
    done = subprocess.run([sys.executable, "-m", "scenarios.cli", "run", str(toml), "--ticks", "5",
                           "--out", str(tmp_path / "runs"), "--no-rrd"], capture_output=True, text=True,
                          timeout=240, cwd=REPO)
    assert done.returncode == 2, done.stderr
    assert "world.plan" in done.stderr and "found by world's process" in done.stderr
    assert "world.log" in done.stderr and "(fix: check the path" in done.stderr
    stack = json.loads(next((tmp_path / "runs").glob("*/stack.json")).read_text())
    assert (tmp_path / "runs" / stack["run_id"] / "logs" / "router.log").is_file()  # it had started
    assert not wait_for_port("127.0.0.1", int(stack["endpoint"].rsplit(":", 1)[1]), 0.5)
