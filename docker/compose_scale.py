"""The `--scale ROLE=0` options that fit docker-compose.yml to a scenario: role services it has no role for.

    python docker/compose_scale.py [--scenario pipca] [--compose docker-compose.yml]

prints e.g. `--scale localizer=0` for a scenario without a localizer, nothing for trinity. A role of
the scenario with no service in the compose file is an error (exit 2) naming the role: the run would
wait for it.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import yaml

from bus.errors import ScenarioError
from scenarios.loader import load_scenario

STACK_SERVICES = frozenset({"router", "conductor", "recorder"})


def scale_options(scenario_name: str, compose_file: Path) -> list[str]:
    """`--scale` options for the role services of `compose_file` that `scenario_name` does not have."""
    scenario = load_scenario(scenario_name)
    roles = set(scenario.role_names)
    services = set(yaml.safe_load(compose_file.read_text())["services"]) - STACK_SERVICES
    missing = sorted(roles - services)
    if missing:
        raise ScenarioError(str(compose_file), f"services.{missing[0]}",
                            f"scenario {scenario.name} has role {missing[0]!r} but the compose file has no service for it",
                            f"add a block `{missing[0]}: {{<<: *role, command: {missing[0]}, volumes: [...]}}` "
                            "like the other roles'")
    return [option for role in sorted(services - roles) for option in ("--scale", f"{role}=0")]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="trinity")
    parser.add_argument("--compose", default="docker-compose.yml")
    args = parser.parse_args(argv)
    try:
        print(" ".join(scale_options(args.scenario, Path(args.compose))))
    except ScenarioError as exc:
        print(f"compose_scale: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
