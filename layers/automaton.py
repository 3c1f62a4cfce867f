"""The functional layer's automaton (thesis §6.2.5.1, Tab. 6.1): a pure transition function and its table.

States: `stopped`, `wandering`, `following_plan`, `reversing`. Each tick the role condenses what it
sees into `Inputs`; `transition(mode, inputs)` returns the next `Mode` and what to do about it (a plan
request, moving on to the next goal). `behaviours(mode, has_plan)` is Tab. 6.1: the vital behaviours
the arbiter enables in that state.

The table, first matching row wins (tests/test_functional_automaton.py checks every row):

| from | condition | to | reason | plan request |
|---|---|---|---|---|
| stopped | the run starts | wandering | start | |
| stopped | a goal is left, localized | following_plan | next_goal | new_goal |
| stopped | a goal is left, not localized | wandering | next_goal | |
| stopped | otherwise | stopped | (kept) | |
| wandering | localized, a goal is left, lost before | following_plan | relocalized | relocalized |
| wandering | localized, a goal is left | following_plan | localized | new_goal |
| wandering | localized, no goal left | stopped | no_goal | |
| wandering | otherwise | wandering | (kept) | |
| following_plan, reversing | not localized | wandering | lost | |
| following_plan | the plan says unreachable / goal_occupied / outside_map | stopped | that status | (next goal) |
| following_plan, reversing | the goal is reached | stopped | goal_reached | (next goal) |
| following_plan | no plan came within the time allowed | stopped | no_plan | |
| following_plan, reversing | a map change touches the path | following_plan | map_changed | map_changed |
| following_plan, reversing | the path is blocked (collision imminent, no progress) | following_plan | blocked | blocked |
| following_plan | with a plan, the target lies behind | reversing | target_behind | |
| following_plan | the plan for the request came this tick, ok | following_plan | plan_ok | |
| reversing | the target lies ahead again | following_plan | target_ahead | |
| following_plan, reversing | otherwise | (kept) | (kept) | |
"""
from __future__ import annotations

from dataclasses import dataclass

STOPPED, WANDERING, FOLLOWING, REVERSING = "stopped", "wandering", "following_plan", "reversing"
STATES = (STOPPED, WANDERING, FOLLOWING, REVERSING)
PLAN_FAILURES = ("unreachable", "goal_occupied", "outside_map")


@dataclass(frozen=True)
class Mode:
    """The automaton's state and why it was entered."""

    state: str
    reason: str


@dataclass(frozen=True)
class Inputs:
    """What the functional role sees at one tick.

    starting: the first tick of the run; localized: the localizer's rule holds; goal_left: a goal
    remains to pursue; plan_status: the status of the plan answering the current request (None while
    none came); plan_new: that plan came this tick; plan_overdue: no plan came within the time allowed; goal_reached: the goal is within
    its tolerance; target_behind / target_ahead: the target's bearing (hysteresis, the role decides);
    blocked: a collision is imminent or no progress was made for too long; map_changed: MMAA put a
    change on the path into the map.
    """

    starting: bool = False
    localized: bool = False
    goal_left: bool = False
    plan_status: str | None = None
    plan_new: bool = False
    plan_overdue: bool = False
    goal_reached: bool = False
    target_behind: bool = False
    target_ahead: bool = False
    blocked: bool = False
    map_changed: bool = False


@dataclass(frozen=True)
class Decision:
    """The next mode, the reason of a plan request to raise (None for none) and whether the current
    goal is done with (reached or given up), so the role moves on to the next one."""

    mode: Mode
    request: str | None = None
    next_goal: bool = False


def transition(mode: Mode, inputs: Inputs) -> Decision:
    """One step of the automaton (module docstring's table)."""
    state, i = mode.state, inputs
    if state == STOPPED:
        if i.starting:
            return Decision(Mode(WANDERING, "start"))
        if i.goal_left:
            if i.localized:
                return Decision(Mode(FOLLOWING, "next_goal"), request="new_goal")
            return Decision(Mode(WANDERING, "next_goal"))
        return Decision(mode)
    if state == WANDERING:
        if i.localized and i.goal_left:
            if mode.reason == "lost":
                return Decision(Mode(FOLLOWING, "relocalized"), request="relocalized")
            return Decision(Mode(FOLLOWING, "localized"), request="new_goal")
        if i.localized:
            return Decision(Mode(STOPPED, "no_goal"))
        return Decision(mode)
    if state not in (FOLLOWING, REVERSING):
        raise ValueError(f"unknown automaton state {state!r}")
    if not i.localized:
        return Decision(Mode(WANDERING, "lost"))
    if state == FOLLOWING and i.plan_status in PLAN_FAILURES:
        return Decision(Mode(STOPPED, i.plan_status), next_goal=True)
    if i.goal_reached:
        return Decision(Mode(STOPPED, "goal_reached"), next_goal=True)
    if state == FOLLOWING and i.plan_status is None and i.plan_overdue:
        return Decision(Mode(STOPPED, "no_plan"))
    if i.map_changed:
        return Decision(Mode(FOLLOWING, "map_changed"), request="map_changed")
    if i.blocked:
        return Decision(Mode(FOLLOWING, "blocked"), request="blocked")
    if state == FOLLOWING:
        if i.plan_status == "ok" and i.target_behind:
            return Decision(Mode(REVERSING, "target_behind"))
        if i.plan_status == "ok" and i.plan_new:
            return Decision(Mode(FOLLOWING, "plan_ok"))
        return Decision(mode)
    if i.target_ahead:
        return Decision(Mode(FOLLOWING, "target_ahead"))
    return Decision(mode)


def behaviours(mode: Mode, has_plan: bool) -> list[str]:
    """Tab. 6.1: the vital behaviours enabled in `mode` (every other one inhibited)."""
    if mode.state == WANDERING:
        return ["wander", "avoid"]
    if mode.state == FOLLOWING:
        return ["goto", "avoid"] if has_plan else ["stop"]
    if mode.state == REVERSING:
        return ["reverse"]
    return ["stop"]
