"""Tasks: object models, a seeded layout sampler and a ground-truth success
predicate for each task. ``get_task(name)`` returns the task object."""

from orion_drake.errors import OrionError
from orion_drake.tasks.base import Task, TaskOutcome
from orion_drake.tasks.cheese_on_plate import CheeseOnPlate
from orion_drake.tasks.chips_on_plate import ChipsOnPlate
from orion_drake.tasks.complex_boat_assembly import ComplexBoatAssembly
from orion_drake.tasks.mug_on_coaster import MugOnCoaster
from orion_drake.tasks.peas_on_plate import PeasOnPlate
from orion_drake.tasks.pour_juice import PourJuice
from orion_drake.tasks.prepare_breakfast import PrepareBreakfast
from orion_drake.tasks.rearrange_mug_box import RearrangeMugBox
from orion_drake.tasks.simple_boat_assembly import SimpleBoatAssembly
from orion_drake.tasks.succulents_in_llama_vase import SucculentsInLlamaVase

TASKS: dict[str, type[Task]] = {
    "mug_on_coaster": MugOnCoaster,
    "peas_on_plate": PeasOnPlate,
    "cheese_on_plate": CheeseOnPlate,
    "chips_on_plate": ChipsOnPlate,
    "succulents_in_llama_vase": SucculentsInLlamaVase,
    "pour_juice": PourJuice,
    "rearrange_mug_box": RearrangeMugBox,
    "prepare_breakfast": PrepareBreakfast,
    "simple_boat_assembly": SimpleBoatAssembly,
    "complex_boat_assembly": ComplexBoatAssembly,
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
