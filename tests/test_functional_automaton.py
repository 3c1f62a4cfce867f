"""The automaton of Tab. 6.1: every row of the transition table in layers/automaton.py, and the behaviours of each state."""
import pytest

from layers.automaton import FOLLOWING, REVERSING, STOPPED, WANDERING, Inputs, Mode, behaviours, transition

S, W, F, R = (Mode(STOPPED, "initial"), Mode(WANDERING, "start"), Mode(FOLLOWING, "plan_ok"),
              Mode(REVERSING, "target_behind"))
ON_PLAN = dict(localized=True, goal_left=True, plan_status="ok")

# (from, inputs, to state, to reason, request, next_goal): one line per row of the table, in its order
ROWS = [
    (S, Inputs(starting=True), WANDERING, "start", None, False),
    (S, Inputs(starting=True, localized=True, goal_left=True), WANDERING, "start", None, False),
    (Mode(STOPPED, "goal_reached"), Inputs(goal_left=True, localized=True), FOLLOWING, "next_goal", "new_goal", False),
    (Mode(STOPPED, "unreachable"), Inputs(goal_left=True), WANDERING, "next_goal", None, False),
    (Mode(STOPPED, "goal_reached"), Inputs(localized=True), STOPPED, "goal_reached", None, False),
    (Mode(WANDERING, "lost"), Inputs(localized=True, goal_left=True), FOLLOWING, "relocalized", "relocalized", False),
    (W, Inputs(localized=True, goal_left=True), FOLLOWING, "localized", "new_goal", False),
    (W, Inputs(localized=True), STOPPED, "no_goal", None, False),
    (W, Inputs(goal_left=True), WANDERING, "start", None, False),
    (F, Inputs(goal_left=True, plan_status="ok", goal_reached=True), WANDERING, "lost", None, False),
    (R, Inputs(goal_left=True, plan_status="ok", target_ahead=True), WANDERING, "lost", None, False),
    (Mode(FOLLOWING, "localized"), Inputs(localized=True, goal_left=True, plan_status="unreachable"),
     STOPPED, "unreachable", None, True),
    (Mode(FOLLOWING, "localized"), Inputs(localized=True, goal_left=True, plan_status="goal_occupied"),
     STOPPED, "goal_occupied", None, True),
    (Mode(FOLLOWING, "localized"), Inputs(localized=True, goal_left=True, plan_status="outside_map"),
     STOPPED, "outside_map", None, True),
    (F, Inputs(**ON_PLAN, goal_reached=True, blocked=True, target_behind=True), STOPPED, "goal_reached", None, True),
    (R, Inputs(**ON_PLAN, goal_reached=True), STOPPED, "goal_reached", None, True),
    (Mode(FOLLOWING, "localized"), Inputs(localized=True, goal_left=True, plan_overdue=True), STOPPED, "no_plan",
     None, False),
    (F, Inputs(**ON_PLAN, map_changed=True, blocked=True), FOLLOWING, "map_changed", "map_changed", False),
    (R, Inputs(**ON_PLAN, map_changed=True), FOLLOWING, "map_changed", "map_changed", False),
    (F, Inputs(**ON_PLAN, blocked=True, target_behind=True), FOLLOWING, "blocked", "blocked", False),
    (R, Inputs(**ON_PLAN, blocked=True), FOLLOWING, "blocked", "blocked", False),
    (F, Inputs(**ON_PLAN, target_behind=True, plan_new=True), REVERSING, "target_behind", None, False),
    (Mode(FOLLOWING, "localized"), Inputs(**ON_PLAN, plan_new=True), FOLLOWING, "plan_ok", None, False),
    (R, Inputs(**ON_PLAN, target_ahead=True), FOLLOWING, "target_ahead", None, False),
    (R, Inputs(**ON_PLAN, target_behind=True), REVERSING, "target_behind", None, False),
    (Mode(FOLLOWING, "target_ahead"), Inputs(**ON_PLAN), FOLLOWING, "target_ahead", None, False),
    (Mode(FOLLOWING, "blocked"), Inputs(localized=True, goal_left=True), FOLLOWING, "blocked", None, False),
]


@pytest.mark.parametrize("start, inputs, state, reason, plan_request, next_goal", ROWS)
def test_every_row_of_the_table(start, inputs, state, reason, plan_request, next_goal):
    decision = transition(start, inputs)
    assert (decision.mode.state, decision.mode.reason, decision.request, decision.next_goal) == \
        (state, reason, plan_request, next_goal)


def test_a_target_behind_without_a_plan_does_not_reverse():
    decision = transition(Mode(FOLLOWING, "localized"), Inputs(localized=True, goal_left=True, target_behind=True))
    assert decision.mode == Mode(FOLLOWING, "localized")


def test_an_unreachable_goal_never_drives_on_blind():
    """A failed plan stops the robot; with no goal left it stays stopped (behaviour stop only)."""
    stopped = transition(Mode(FOLLOWING, "localized"),
                         Inputs(localized=True, goal_left=True, plan_status="unreachable")).mode
    assert behaviours(stopped, has_plan=False) == ["stop"]
    assert transition(stopped, Inputs(localized=True, goal_left=False)).mode == stopped


def test_behaviours_of_tab_6_1():
    assert behaviours(S, False) == ["stop"]
    assert behaviours(W, False) == ["wander", "avoid"]
    assert behaviours(F, False) == ["stop"]
    assert behaviours(F, True) == ["goto", "avoid"]
    assert behaviours(R, True) == ["reverse"]


def test_an_unknown_state_is_an_error():
    with pytest.raises(ValueError, match="unknown automaton state"):
        transition(Mode("dancing", "x"), Inputs())
