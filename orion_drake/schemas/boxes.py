"""boxes.json: first-frame object boxes for plan generation (needed for
RGB-only videos), ``{"objects": [{"name": "mug", "box": [x0, y0, x1, y1]},
...]}`` in pixels, the name optional; a bare list of the objects is read too.
Unknown keys are refused (a typo is named, not ignored)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

from pydantic import ConfigDict, Field, field_validator

from orion_drake.schemas.common import Finite, Strict, read_json, validated

MAX_BOXES = 256
"""Most boxes a file may give."""
MAX_NAME = 200
"""Longest name of a box, characters."""


class Box(Strict):
    """One object: its name (a word or a few, one line) and its first-frame
    box [x0, y0, x1, y1] (px, x1 > x0 and y1 > y0; parts outside the image
    are cut off)."""

    model_config = ConfigDict(strict=True)

    name: str | None = None
    box: Annotated[list[Finite], Field(min_length=4, max_length=4)]

    @field_validator("name")
    @classmethod
    def _one_line(cls, name: str | None) -> str | None:
        if name is None:
            return None
        if not name.strip():
            raise ValueError("must not be empty")
        if len(name) > MAX_NAME:
            raise ValueError(f"longer than {MAX_NAME} characters")
        if any(ord(c) < 32 or ord(c) == 127 for c in name):
            raise ValueError("must be one line without control characters")
        return name

    @field_validator("box")
    @classmethod
    def _ordered(cls, box: list[float]) -> list[float]:
        x0, y0, x1, y1 = box
        if x1 <= x0:
            raise ValueError(f"x1 {x1:g} <= x0 {x0:g} (a box is [x0, y0, x1, y1])")
        if y1 <= y0:
            raise ValueError(f"y1 {y1:g} <= y0 {y0:g} (a box is [x0, y0, x1, y1])")
        return box


class BoxesFile(Strict):
    """A boxes.json file: at least one object box."""

    model_config = ConfigDict(strict=True)

    objects: Annotated[list[Box], Field(min_length=1, max_length=MAX_BOXES)]


def load_boxes_file(path: Path) -> BoxesFile:
    """The boxes.json ``path`` read (strict UTF-8 JSON) and validated; one
    ``OrionError`` naming the file and the box (``objects[i]``) otherwise."""
    value = read_json(Path(path))
    if isinstance(value, list):
        value = {"objects": value}
    return validated(BoxesFile, value, path)
