"""Turns a scenario's roles into ready-to-start Nodes: imports each implementation and builds its context."""
from __future__ import annotations

from bus.errors import ScenarioError
from bus.keys import RunKeys
from bus.node import Node
from bus.participant import Context, Participant
from bus.r250 import stream_for
from bus.transport import Transport
from bus.scenario import RoleSpec, Scenario, import_impl


def make_participant(scenario: Scenario, spec: RoleSpec, impl: str | None = None) -> tuple[Participant, Context]:
    """Instantiate a role's implementation (or `impl`, for a swap) with its context; period from the spec."""
    chosen = impl or spec.impl
    cls = import_impl(chosen, str(scenario.path), f"roles.{spec.name}.impl")
    participant = cls()
    if spec.period_given:
        participant.period = spec.period
    ctx = Context(role=spec.name, scenario=scenario, params=spec.params, rng=stream_for(scenario.seed, spec.name),
                  dt_s=scenario.dt_s, run_seed=scenario.seed)
    return participant, ctx


def make_node(scenario: Scenario, role: str, keys: RunKeys, transport: Transport, impl: str | None = None,
              checkpoints: bool = True, takeover: dict | None = None) -> Node:
    """The Node of one role of `scenario`; ScenarioError when the scenario has no such role."""
    try:
        spec = scenario.role(role)
    except KeyError:
        raise ScenarioError(str(scenario.path), "roles", f"there is no role {role!r}",
                            f"use one of: {', '.join(scenario.role_names)}") from None
    participant, ctx = make_participant(scenario, spec, impl)
    return Node(participant, role, ctx, keys, transport, impl=impl or spec.impl, checkpoints=checkpoints,
                takeover=takeover)
