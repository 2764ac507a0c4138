"""User-facing errors: one clear message that names the file, key or field."""

import sys
from typing import Callable


class OrionError(Exception):
    """An error caused by the user's input (a file, a flag, a scenario key).

    The command-line tools print its message on one line and exit with status 2.
    """


class ScenarioError(OrionError):
    """A scenario YAML file that cannot be loaded or built."""


def run_cli(body: Callable[[], "int | None"]) -> int:
    """Runs a command-line tool's ``body``: an ``OrionError`` prints one
    ``error:`` line to stderr and gives exit status 2; otherwise the status
    ``body`` returns (0 when it returns None)."""
    try:
        code = body()
    except OrionError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0 if code is None else int(code)
