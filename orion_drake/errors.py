"""User-facing errors: one clear message that names the file, key or field."""


class OrionError(Exception):
    """An error caused by the user's input (a file, a flag, a scenario key).

    The command-line tools print its message on one line and exit with status 2.
    """


class ScenarioError(OrionError):
    """A scenario YAML file that cannot be loaded or built."""
