"""The library's own exceptions. Only the CLI prints and exits."""

from __future__ import annotations


class RocksightError(Exception):
    """Base class of every error rocksight raises on purpose."""


class InputError(RocksightError, ValueError):
    """Bad input: a file or an argument the user can fix.

    The CLI prints ``str(error)`` as one line and exits with code 2.
    """

    def __init__(self, problem: str, path: str | None = None):
        self.path = None if path is None else str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}" if self.path else problem)


class MissingDependencyError(RocksightError, ImportError):
    """An optional heavy dependency is not installed."""

    def __init__(self, package: str, extra: str):
        super().__init__(f"{package} is not installed: pip install 'rocksight[{extra}]'")
