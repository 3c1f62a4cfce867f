"""Errors and warnings about recording files: which file is wrong, what is wrong, how to fix it."""
from __future__ import annotations


class RecordingError(Exception):
    """A recording cannot be read or used: names the file, the problem and the fix."""

    def __init__(self, file: str, problem: str, fix: str = ""):
        self.file, self.problem, self.fix = str(file), problem, fix
        message = f"{self.file}: {problem}"
        super().__init__(f"{message} (fix: {fix})" if fix else message)


class RecordingWarning(UserWarning):
    """A recording is readable only in part (cut off by a crash), or was made in another environment."""
