"""The project's two error families: the user's files are wrong, or a component misbehaved at run time."""
from __future__ import annotations

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2  # simrob's exit codes: done, a run failed, bad input
ERROR_PREFIX = "simrob: error: "                # how simrob's stderr line of a bad input begins


class ScenarioError(Exception):
    """A scenario (or a file it names) is wrong: says which file, which field and how to fix it."""

    def __init__(self, file: str, field: str, problem: str, fix: str = ""):
        self.file, self.field, self.problem, self.fix = str(file), field, problem, fix
        message = f"{self.file}: {field}: {problem}"
        super().__init__(f"{message} (fix: {fix})" if fix else message)


class SimulationError(Exception):
    """A component misbehaved during a run: says which role, at which tick, on which key."""

    def __init__(self, role: str, tick: int | None, key: str | None, problem: str):
        self.role, self.tick, self.key, self.problem = role, tick, key, problem
        where = f"role {role!r}"
        if tick is not None:
            where += f" at tick {tick}"
        if key is not None:
            where += f" on key {key!r}"
        super().__init__(f"{where}: {problem}")
