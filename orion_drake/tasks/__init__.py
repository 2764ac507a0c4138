"""Tasks: object models, a seeded layout sampler and a ground-truth success
predicate for each task. ``get_task(name)`` returns the task object."""

from orion_drake.errors import OrionError
from orion_drake.tasks.base import Task, TaskOutcome
from orion_drake.tasks.cheese_on_plate import CheeseOnPlate
from orion_drake.tasks.mug_on_coaster import MugOnCoaster
from orion_drake.tasks.peas_on_plate import PeasOnPlate

TASKS: dict[str, type[Task]] = {
    "mug_on_coaster": MugOnCoaster,
    "peas_on_plate": PeasOnPlate,
    "cheese_on_plate": CheeseOnPlate,
}


def get_task(name: str) -> Task:
    """The task called ``name``; an ``OrionError`` lists the known ones otherwise."""
    try:
        return TASKS[name]()
    except KeyError:
        raise OrionError(
            f"unknown task '{name}' (known: {', '.join(sorted(TASKS))})"
        ) from None


__all__ = ["Task", "TaskOutcome", "TASKS", "get_task"]
