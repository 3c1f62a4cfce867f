"""The deliberative role on the Trinity maps, driven by a stand-in functional role defined here:

    stand-in functional --plan_request, map_updates--> deliberative --plan, doors--> (recorded)
    director --set_door--> deliberative

A new request id gets a plan, the same id none; an inserted box changes the next plan; a closed door
makes room1 unreachable; bad requests, map updates and door events are counted, never crash the role;
the same bytes in-process twice, over Zenoh and under other CPU kernels.
"""
import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from bus.codec import encode_value
from bus.errors import ScenarioError
from bus.inproc import run_scenario
from bus.launcher import run_zenoh
from bus.participant import Participant
from scenarios.loader import load_scenario

ROOT = Path(__file__).resolve().parents[1]
TRINITY = ROOT / "scenarios" / "trinity"
START, ROOM1 = [1.15, 0.68], [0.2, 2.2]
BOX = [[1.0, 1.3], [1.3, 1.3], [1.3, 1.4], [1.0, 1.4]]          # across corridor_c, on the way to room1


def thaw(value):
    """A frozen scenario value (mappingproxy, tuple) as plain dicts and lists."""
    if hasattr(value, "items"):
        return {k: thaw(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [thaw(v) for v in value]
    return value


class StandInFunctional(Participant):
    """Writes the plan requests and map updates of its `script` param at their ticks: a list of
    {tick, request: {...}} and {tick, map_updates: {...}} tables."""

    role = "functional"
    period = 1
    reads = ("deliberative/plan",)

    def setup(self, ctx):
        self.script = {}
        for item in ctx.params["script"]:
            self.script.setdefault(item["tick"], {}).update({k: v for k, v in item.items() if k != "tick"})

    def step(self, tick, bb):
        due = self.script.get(tick, {})
        out = {}
        if "request" in due:
            out["plan_request"] = thaw(due["request"])
        if "map_updates" in due:
            out["map_updates"] = thaw(due["map_updates"])
        return out


def request(rid, goal, reason="new_goal", start=START):
    return {"request_id": rid, "start_m": start, "goal_m": goal, "reason": reason}


SCRIPT = [
    {"tick": 1, "request": request(1, ROOM1)},
    {"tick": 4, "map_updates": {"version": 1, "ops": [{"op": "add", "id": "box", "points_m": BOX, "closed": True}]},
     "request": request(2, ROOM1, "map_changed")},
    {"tick": 6, "request": request(3, [3.0, 1.0])},
    {"tick": 7, "request": request(4, [1.0, 0.5])},
    {"tick": 8, "request": {"request_id": 5, "start_m": "here", "goal_m": ROOM1, "reason": "new_goal"}},
    {"tick": 9, "map_updates": {"version": 2, "ops": [{"op": "remove", "id": "nothing"}]}, "request": request(6, ROOM1)},
    {"tick": 14, "request": request(7, ROOM1, "blocked")},
    {"tick": 15, "request": request(7, ROOM1, "blocked")},
]


def write_scenario(tmp_path: Path, script=SCRIPT, extra: str = "") -> Path:
    lines = []
    for item in script:
        lines.append(f"  {to_toml(item)},")
    text = textwrap.dedent(f"""
        [run]
        name = "plan"
        seed = 3
        dt_s = 0.05
        ticks = 18
        [roles.functional]
        impl = "tests.test_deliberative:StandInFunctional"
        script = [
        {{}}
        ]
        [roles.deliberative]
        impl = "layers.deliberative:Deliberative"
        {extra}
        [maps]
        plan = "plan.dxf"
        regions = "regions.dxf"
        topology = "topology.txt"
        [[events]]
        at_tick = 11
        action = "set_door"
        name = "door1"
        state = "closed"
        [[events]]
        at_tick = 12
        action = "set_door"
        name = "door99"
        state = "closed"
    """).replace("{}", "\n".join(lines))
    for name in ("plan.dxf", "regions.dxf", "topology.txt"):
        shutil.copy(TRINITY / name, tmp_path / name)
    path = tmp_path / "scenario.toml"
    path.write_text(text)
    return path


def to_toml(value) -> str:
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {to_toml(v)}" for k, v in value.items()) + "}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(to_toml(v) for v in value) + "]"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    return repr(value)


def run(path: Path):
    writes = {}
    result = run_scenario(load_scenario(path), observer=lambda tick, w: writes.update(
        {(tick, k): v for k, v in w.items() if k.split("/")[-2:-1] == ["deliberative"]}))
    plans = {t: v for (t, k), v in writes.items() if k.endswith("/plan")}
    doors = {t: v for (t, k), v in writes.items() if k.endswith("/doors")}
    return result, plans, doors


@pytest.fixture(scope="module")
def trinity_run(tmp_path_factory):
    return run(write_scenario(tmp_path_factory.mktemp("plan")))


def test_every_new_request_gets_a_plan_and_bad_input_a_status(trinity_run):
    _, plans, doors = trinity_run
    by_id = {p["request_id"]: p for p in plans.values()}
    assert sorted(by_id) == [1, 2, 3, 4, 6, 7] and len(plans) == 6        # 5 malformed, 7 once
    first = by_id[1]
    assert first["status"] == "ok" and first["regions"] == [6, 8, 1] and first["preplanned"]
    assert np.linalg.norm(first["waypoints_m"][0] - START) < 0.02 and np.linalg.norm(first["waypoints_m"][-1] - ROOM1) < 0.02
    assert by_id[3]["status"] == "outside_map" and by_id[4]["status"] == "goal_occupied"
    assert by_id[3]["waypoints_m"].shape == (0, 2)
    assert by_id[6]["status"] == "ok"                                         # the bad update changed nothing
    assert by_id[7]["status"] == "unreachable" and by_id[7]["fallback"]       # door1 closed at tick 11, seen at 12
    assert doors[12]["states"]["door1"] == "closed" and doors[12]["dropped"] == 2   # request 5, update 2
    assert doors[13]["dropped"] == 3                                          # door99 names no door


def test_an_inserted_box_changes_the_next_plan(trinity_run):
    _, plans, _ = trinity_run
    by_id = {p["request_id"]: p for p in plans.values()}
    before, after = by_id[1]["waypoints_m"], by_id[2]["waypoints_m"]
    assert by_id[2]["status"] == "ok"
    from shapely.geometry import LineString, Polygon
    box = Polygon(BOX)
    assert LineString(before).intersects(box)
    assert LineString(after).distance(box) > 0.10 and by_id[2]["length_m"] > by_id[1]["length_m"]


def test_same_plan_bytes_twice_in_process_and_over_zenoh(trinity_run, tmp_path):
    path = write_scenario(tmp_path)
    first, plans, _ = trinity_run
    again, plans_again, _ = run(path)
    assert again.fingerprint == first.fingerprint
    assert encode_value(sorted(plans.items())) == encode_value(sorted(plans_again.items()))
    over_zenoh = run_zenoh(load_scenario(path), tmp_path / "z", "det-plan", record=False)
    assert over_zenoh.fingerprint == first.fingerprint and over_zenoh.dropped == over_zenoh.forged == 0


def test_same_fingerprint_with_other_cpu_kernels(trinity_run, tmp_path):
    path = write_scenario(tmp_path)
    code = textwrap.dedent(f"""
        from bus.inproc import run_scenario
        from scenarios.loader import load_scenario
        print(run_scenario(load_scenario({str(path)!r})).fingerprint)
    """)
    env = dict(os.environ, NPY_DISABLE_CPU_FEATURES="AVX512_ICL AVX512_SPR X86_V4 AVX2 FMA3 X86_V3",
               GLIBC_TUNABLES="glibc.cpu.hwcaps=-AVX2,-FMA")
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().splitlines()[-1] == trinity_run[0].fingerprint


def test_checkpoint_restores_doors_and_map(tmp_path):
    from bus.participant import Context, Entry, Snapshot
    from bus.r250 import R250
    from layers.deliberative import Deliberative
    scenario = load_scenario(write_scenario(tmp_path))
    spec = scenario.role("deliberative")
    role = Deliberative()
    role.setup(Context("deliberative", scenario, spec.params, R250(1), 0.05, 3))
    entries = {"director/events": Entry([{"action": "set_door", "name": "door2", "state": "closed"}], 0, 1),
               "functional/map_updates": Entry({"version": 1, "ops": SCRIPT[1]["map_updates"]["ops"]}, 0, 1),
               "functional/plan_request": Entry(request(1, ROOM1), 0, 1)}
    out = role.step(1, Snapshot("deliberative", 1, frozenset(role.reads), entries))
    twin = Deliberative()
    twin.setup(Context("deliberative", scenario, spec.params, R250(1), 0.05, 3))
    twin.restore(role.state())
    entries["functional/plan_request"] = Entry(request(2, [2.2, 2.2]), 1, 2)
    snap = Snapshot("deliberative", 2, frozenset(role.reads), {k: v for k, v in entries.items() if k != "director/events"})
    a, b = role.step(2, snap), twin.step(2, snap)
    assert out["plan"]["status"] == "ok" and a["plan"]["status"] == "unreachable"     # room2's only door: door2
    assert encode_value(a) == encode_value(b)


def test_bad_params_are_scenario_errors(tmp_path):
    for extra, field in (("cell_m = 0", "cell_m"), ("simplify = \"spline\"", "simplify"), ("preplan = 1", "preplan"),
                         ("inflation_m = 2.0", "inflation_m"), ("request_key = \"plan\"", "request_key"),
                         ("speed = 1", "speed")):
        with pytest.raises(ScenarioError, match=field):
            load_scenario(write_scenario(tmp_path, extra=extra))


def test_the_cli_prints_every_plan_and_the_sidecar_has_its_wall_time(trinity_run, tmp_path):
    from tests.conftest import run_cli
    path = write_scenario(tmp_path)
    done = run_cli("run", str(path), "--transport", "inproc", "--no-rrd", "--out", str(tmp_path / "run"))
    assert done.returncode == 0, done.stderr
    lines = [line for line in done.stdout.splitlines() if line.strip().startswith("plan ")]
    assert [line.split(":")[1].split(",")[0].strip() for line in lines] == \
        ["ok", "ok", "outside_map", "goal_occupied", "ok", "unreachable"]
    assert "fallback" in lines[-1] and [int(line.split()[1]) for line in lines] == [1, 2, 3, 4, 6, 7]
    assert f"fingerprint  {trinity_run[0].fingerprint}" in done.stdout
    recording = next(line.split()[1] for line in done.stdout.splitlines() if line.strip().startswith("recording"))
    timings = json.loads((Path(recording).parent / "run.json").read_text())["planning"]   # never in the MCAP
    assert [t["request_id"] for t in timings] == [1, 2, 3, 4, 6, 7] and all(t["same"] for t in timings)
    assert all(t["wall_ms"] > 0 for t in timings)


def test_a_hot_swap_mid_run_keeps_the_fingerprint_and_the_role_never_reads_the_truth(trinity_run, tmp_path):
    from bus.inproc import Swap
    from bus.keys import GROUND_TRUTH_KEYS
    from layers.deliberative import Deliberative
    assert not set(Deliberative.reads) & GROUND_TRUTH_KEYS
    scenario = load_scenario(write_scenario(tmp_path))
    swapped = run_scenario(scenario, swaps=[Swap("deliberative", "layers.deliberative:Deliberative", 13)])
    assert swapped.fingerprint == trinity_run[0].fingerprint        # door1 closed and the box survive the swap

