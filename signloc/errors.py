"""Errors that the command line turns into exit status 2 with one clear line."""

from __future__ import annotations

from os import PathLike


class SignlocError(Exception):
    """Bad input from the user: a file, a config value, a plugin name.

    The message names the file (and line or key where known) and the problem;
    the CLI prints it as one line and exits with status 2.
    """

    def __init__(
        self,
        problem: str,
        *,
        path: str | PathLike[str] | None = None,
        line: int | None = None,
        key: str | None = None,
    ) -> None:
        self.problem = problem
        self.path = None if path is None else str(path)
        self.line = line
        self.key = key
        super().__init__(self.format())

    def format(self) -> str:
        where = ""
        if self.path is not None:
            where = self.path
            if self.line is not None:
                where += f":{self.line}"
            where += ": "
        if self.key is not None:
            where += f"{self.key}: "
        return f"{where}{self.problem}"


class PluginNotFound(SignlocError):
    """An unknown plugin name; the message lists the available ones."""
