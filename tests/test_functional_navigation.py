"""End to end, the five roles of scenarios/trinity in one process: the robot plans, follows its plans and
reaches its goals without a collision; from an unknown start it wanders until it is localized first."""
import math
from pathlib import Path

from bus.inproc import run_scenario
from scenarios.experiments.navigation import absolute_paths
from scenarios.loader import load_scenario

NAV = Path(__file__).resolve().parents[1] / "scenarios" / "trinity" / "scenario.toml"
LOCALIZER_ERROR_M = 0.03      # the estimate's error the goal tolerance is measured with


def nav_scenario(tmp_path: Path, goals: str, ticks: int, localizer: str, extra: str = "") -> Path:
    text = absolute_paths(NAV.read_text())
    text = text.replace('particles = 500\ninit = "uniform"', localizer)
    start = text.index("goals = [")
    text = text[:start] + f"goals = {goals}" + text[text.index("\n", start):]
    text = text.replace("ticks = 6000", f"ticks = {ticks}") + extra
    path = tmp_path / "scenario.toml"
    path.write_text(text)
    return path


class Watch:
    """What a run did, from every tick's writes: state changes with the true position, requests, plans."""

    def __init__(self):
        self.truth, self.changes, self.requests, self.plans, self.collisions = None, [], [], [], 0
        self.behaviours_seen = set()

    def __call__(self, tick, writes):
        if "world/truth" in writes:
            self.truth = writes["world/truth"]["pose"]
        if "world/collisions" in writes:
            self.collisions = writes["world/collisions"]["count"]
        state = writes.get("functional/state")
        if state is not None:
            self.behaviours_seen.add(tuple(state["behaviours"]))
            if not self.changes or self.changes[-1][1:3] != (state["state"], state["reason"]):
                self.changes.append((tick, state["state"], state["reason"], state["goal_index"], self.truth))
        if "functional/plan_request" in writes:
            self.requests.append((tick, writes["functional/plan_request"], self.truth))
        if "deliberative/plan" in writes:
            self.plans.append(writes["deliberative/plan"])


def test_a_goal_through_a_door_from_a_known_start_is_reached_without_collision(tmp_path):
    """From the corridor into room4: the plan passes door4; the robot stops within the tolerance."""
    scenario = load_scenario(nav_scenario(tmp_path, "[[0.46, 0.50]]", 460, 'particles = 100\ninit = "known"'))
    watch = Watch()
    run_scenario(scenario, observer=watch)
    reached = [c for c in watch.changes if c[2] == "goal_reached"]
    assert len(reached) == 1 and reached[0][3] == -1, watch.changes       # the goal done, none left
    truth = reached[0][4]
    assert math.hypot(truth[0] - 0.46, truth[1] - 0.50) <= 0.05 + LOCALIZER_ERROR_M, truth
    assert watch.collisions == 0 and watch.changes[-1][1] == "stopped"
    assert [p["status"] for p in watch.plans] == ["ok"] and len(watch.requests) == 1
    assert watch.plans[0]["length_m"] > 1.0          # round through door4, not the 0.71 m through the wall
    assert ("goto", "avoid") in watch.behaviours_seen and ("stop",) in watch.behaviours_seen


def test_from_an_unknown_start_it_wanders_until_localized_then_plans_and_reaches_the_goal(tmp_path):
    goal = (0.46, 1.97)
    scenario = load_scenario(nav_scenario(tmp_path, "[[0.46, 1.97]]", 760, 'particles = 500\ninit = "uniform"'))
    watch = Watch()
    run_scenario(scenario, observer=watch)
    assert watch.changes[0][1:3] == ("wandering", "start")
    assert ("wander", "avoid") in watch.behaviours_seen
    tick, request, truth = watch.requests[0]
    assert request["reason"] == "new_goal" and tick > 20
    assert math.hypot(request["start_m"][0] - truth[0], request["start_m"][1] - truth[1]) <= 0.05
    assert math.hypot(truth[0] - 1.15, truth[1] - 0.68) > 0.05                # it moved while searching
    reached = [c for c in watch.changes if c[2] == "goal_reached"]
    assert reached, watch.changes
    truth = reached[0][4]
    assert math.hypot(truth[0] - goal[0], truth[1] - goal[1]) <= 0.05 + LOCALIZER_ERROR_M, truth
    assert watch.collisions == 0
