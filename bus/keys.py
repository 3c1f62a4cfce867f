"""Key expressions of one run's key space: `simrob/<run_id>/...` and the role/entry names inside it."""
from __future__ import annotations

import re

ROOT = "simrob"
_NAME = re.compile(r"^[a-z][a-z0-9_]*$")

#: Roles of the control system: they never see the world's ground truth.
CONTROL_ROLES = frozenset({"localizer", "vital", "functional", "deliberative"})
#: Entries that only the world, the recorder and metric roles may read.
GROUND_TRUTH_KEYS = frozenset({"world/truth"})


def valid_name(name: str) -> bool:
    """True for a role or entry name: lower case letters, digits and '_', starting with a letter."""
    return bool(_NAME.match(name))


def split_key(key: str) -> tuple[str, str]:
    """'role/entry' -> ('role', 'entry'); raises ValueError for anything else."""
    parts = key.split("/")
    if len(parts) != 2 or not all(valid_name(p) for p in parts):
        raise ValueError(f"blackboard key {key!r} is not of the form 'role/entry'")
    return parts[0], parts[1]


class RunKeys:
    """The key expressions of one run, `P = simrob/<run_id>` (DESIGN §3)."""

    def __init__(self, run_id: str):
        if not re.match(r"^[A-Za-z0-9_.-]+$", run_id):
            raise ValueError(f"run id {run_id!r} may hold only letters, digits, '_', '.', '-'")
        self.run_id = run_id
        self.prefix = f"{ROOT}/{run_id}"

    def bb(self, key: str) -> str:
        """'role/entry' -> 'P/bb/role/entry'."""
        return f"{self.prefix}/bb/{key}"

    def bb_of_role(self, role: str) -> str:
        return f"{self.prefix}/bb/{role}/**"

    @property
    def bb_all(self) -> str:
        return f"{self.prefix}/bb/**"

    def bb_key_of(self, keyexpr: str) -> str | None:
        """'P/bb/role/entry' -> 'role/entry', None when the expression is not a blackboard key."""
        head = f"{self.prefix}/bb/"
        if not keyexpr.startswith(head):
            return None
        rest = keyexpr[len(head):]
        try:
            split_key(rest)
        except ValueError:
            return None
        return rest

    @property
    def grant(self) -> str:
        return f"{self.prefix}/clock/grant"

    def done(self, role: str) -> str:
        return f"{self.prefix}/clock/done/{role}"

    @property
    def done_all(self) -> str:
        return f"{self.prefix}/clock/done/*"

    def alive(self, role: str, instance: str) -> str:
        """The liveliness token of one process serving `role` (several may, during a swap or a restart)."""
        return f"{self.prefix}/alive/{role}/{instance}"

    def alive_of_role(self, role: str) -> str:
        return f"{self.prefix}/alive/{role}/*"

    @property
    def alive_all(self) -> str:
        return f"{self.prefix}/alive/*/*"

    def state(self, role: str) -> str:
        """Where a role's latest checkpoint is served (by the conductor; it arrives inside the role's done)."""
        return f"{self.prefix}/state/{role}"

    def ctl(self, name: str) -> str:
        return f"{self.prefix}/ctl/{name}"

    def last_segment(self, keyexpr: str) -> str:
        return keyexpr.rsplit("/", 1)[-1]
