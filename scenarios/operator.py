"""The operator's actions during a run (`simrob goal`, `simrob edit`): director events sent to the conductor,
which hands them to the director at the next tick boundary; recorded like every event, so replays repeat them."""
from __future__ import annotations

import time
import uuid
from pathlib import Path
from typing import Any

from bus.acl import OPERATOR
from bus.codec import CodecError, decode_value, encode_value
from bus.errors import ScenarioError, SimulationError
from bus.keys import RunKeys

ANSWER_TIMEOUT_S = 30.0
RESEND_S = 1.0
DOOR_STATES = ("open", "closed")


def goal_event(x_m: float, y_m: float) -> dict[str, Any]:
    """The functional layer's operator goal (docs/control-keys.md)."""
    return {"action": "goal", "goal_m": [float(x_m), float(y_m)]}


def edit_event(action: str, args: Any) -> dict[str, Any]:
    """An `simrob edit ACTION ...` command line -> the world's director event (world.participant)."""
    if action == "add-object":
        event: dict[str, Any] = {"action": "add_object", "name": args.name, "shape": args.shape,
                                 "pose": list(args.pose)}
        if args.shape == "box":
            event["size_m"] = list(args.size)
        else:
            event.update(radius_m=args.radius, height_m=args.height)
    elif action == "move-object":
        event = {"action": "move_object", "name": args.name, "pose": list(args.pose)}
    elif action == "remove-object":
        event = {"action": "remove_object", "name": args.name}
    elif action == "teleport":
        event = {"action": "teleport_robot", "pose": list(args.pose)}
    else:
        event = {"action": "set_door", "name": args.name, "state": args.state}
    return event


def check_event(scenario: Any, event: dict[str, Any]) -> None:
    """Refuse, before sending, an event the run's roles could not use (ScenarioError naming the field)."""
    from world.config import WORLD_ACTIONS, parse_edit
    where = f"simrob {'goal' if event['action'] == 'goal' else 'edit'}"
    if event["action"] in WORLD_ACTIONS:
        parse_edit(where, event["action"], event, scenario.directory)
    elif event["action"] == "set_door" and event["state"] not in DOOR_STATES:
        raise ScenarioError(where, "state", f"{event['state']!r} is not a door state", "say open or closed")
    if "director" not in scenario.role_names:
        raise ScenarioError(str(scenario.path), "roles", "the scenario has no director to publish events",
                            "add [roles.director] impl = \"bus.director:Director\"")


def send_events(scenario: Any, endpoint: str, run_id: str, credentials: Path | None,
                events: list[dict[str, Any]], tls: Path | None = None) -> int:
    """Send `events` as the operator and wait for the conductor's answer; returns the tick they take
    effect at (the director publishes them then; the world and the layers see them one tick later)."""
    from bus.process import connect

    for event in events:
        check_event(scenario, event)
    keys = RunKeys(run_id)
    transport = connect(endpoint, OPERATOR, credentials, tls=tls)
    nonce = uuid.uuid4().hex
    answer: dict[str, Any] = {}

    def on_answer(_keyexpr: str, payload: bytes) -> None:
        try:
            message = decode_value(bytes(payload))
        except CodecError:
            return
        if isinstance(message, dict) and (message.get("nonce") == nonce or nonce in message.get("nonces", ())):
            answer.update(message)

    request = encode_value({"nonce": nonce, "events": events})

    def ask() -> None:  # again every second until answered: the conductor takes a nonce once
        if not answer:
            transport.put(keys.ctl("event"), request)
            transport.loop.call_later(RESEND_S, ask)

    transport.subscribe(keys.ctl("operator"), on_answer)
    transport.subscribe(keys.ctl("operator_refused"), on_answer)
    transport.loop.call_later(0.1, ask)  # let the subscriptions reach the router first
    deadline = time.monotonic() + ANSWER_TIMEOUT_S
    transport.loop.run(until=lambda: bool(answer) or time.monotonic() > deadline)
    transport.close()
    if not answer:
        raise SimulationError("operator", None, keys.ctl("event"),
                              f"no conductor answered within {ANSWER_TIMEOUT_S:g} s; is run {run_id} going at "
                              f"{endpoint}?")
    if "reason" in answer:
        raise SimulationError("operator", None, keys.ctl("event"), f"the conductor refused: {answer['reason']}")
    return int(answer["tick"])
