"""User-facing errors and the command-line contract.

- an ``OrionError`` (bad input: a file, a flag, a scenario key) prints one
  ``error:`` line naming the file, key or field and exits with status 2;
- Ctrl-C prints one line and exits with status 130;
- any other exception is a bug: the traceback goes to a log file, one line
  names it, and the status is 1. No bare traceback reaches the terminal.
"""

import datetime
import os
import sys
import traceback
from pathlib import Path
from collections.abc import Callable


class OrionError(Exception):
    """An error caused by the user's input (a file, a flag, a scenario key).

    The command-line tools print its message on one line and exit with status 2.
    """


class ScenarioError(OrionError):
    """A scenario YAML file that cannot be loaded or built."""


EXIT_BAD_INPUT = 2
EXIT_BUG = 1
EXIT_INTERRUPTED = 130


def log_dir() -> Path:
    """Where the tools write the tracebacks of their bugs: ``$ORION_DRAKE_LOGS``,
    else ``logs/`` in the cache folder (``plan_cache.cache_dir``)."""
    root = os.environ.get("ORION_DRAKE_LOGS")
    if root:
        return Path(root)
    from orion_drake.plan_cache import cache_dir

    return cache_dir() / "logs"


def _write_log(tool: str, error: BaseException) -> Path | None:
    """The traceback of ``error`` in a new log file (None: none could be written)."""
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    try:
        folder = log_dir()
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / f"{tool}-{stamp}-{os.getpid()}.log"
        path.write_text(f"{tool}: {' '.join(sys.argv)}\n"
                        + "".join(traceback.format_exception(error)))
        return path
    except OSError:
        return None


def _one_line(text: str, limit: int = 300) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= limit else text[:limit - 3] + "..."


def run_cli(body: Callable[[], "int | None"], tool: str = "orion_drake",
            resumable: bool = False) -> int:
    """Runs a command-line tool's ``body`` under the contract above and returns
    the exit status (``body``'s own, 0 when it returns None). ``resumable``:
    an interrupted run is resumed by running the same command again."""
    try:
        code = body()
    except OrionError as e:
        print(f"error: {_one_line(e, 2000)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        hint = "; rerun the same command to resume" if resumable else ""
        print(f"error: interrupted{hint}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as e:  # A bug: its traceback goes to a log, not the terminal.
        log = _write_log(tool, e)
        where = f"the traceback is in {log}" if log else "no log could be written"
        print(f"error: internal error ({type(e).__name__}: {_one_line(e)}); {where}",
              file=sys.stderr)
        return EXIT_BUG
    return 0 if code is None else int(code)
