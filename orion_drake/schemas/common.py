"""Shared pieces of the format schemas: finite numbers, strict JSON reading,
and one error line per invalid file."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated, Any, TypeVar

from pydantic import AfterValidator, BaseModel, ConfigDict, ValidationError

from orion_drake.errors import OrionError

MAX_JSON_BYTES = 64 * 1024 * 1024
"""Largest JSON file a reader accepts, bytes."""
MAX_JSON_DEPTH = 64
"""Deepest nesting of arrays and objects a reader accepts."""


def _finite(x: float) -> float:
    if not math.isfinite(x):
        raise ValueError("must be a finite number")
    return x


Finite = Annotated[float, AfterValidator(_finite)]
"""A float that is neither NaN nor infinite."""


class Strict(BaseModel):
    """A schema that refuses unknown keys (a typo is named, not ignored)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class Open(BaseModel):
    """A schema that keeps unknown keys (formats that allow extensions)."""

    model_config = ConfigDict(extra="allow", allow_inf_nan=False)


M = TypeVar("M", bound=BaseModel)


def _reject_constant(name: str):
    raise ValueError(f"{name} is not a number JSON allows")


def _depth(value: Any, limit: int) -> int:
    stack = [(value, 1)]
    deepest = 0
    while stack:
        v, d = stack.pop()
        deepest = max(deepest, d)
        if deepest > limit:
            return deepest
        if isinstance(v, dict):
            stack.extend((x, d + 1) for x in v.values())
        elif isinstance(v, list):
            stack.extend((x, d + 1) for x in v)
    return deepest


def read_json(path: Path) -> Any:
    """The JSON value of the file ``path``: UTF-8, strict JSON (no NaN or
    Infinity), at most ``MAX_JSON_BYTES`` and ``MAX_JSON_DEPTH`` deep; an
    ``OrionError`` naming the file otherwise."""
    path = Path(path)
    try:
        with open(path, "rb") as f:  # A bounded read: a device or a pipe may not end.
            data = f.read(MAX_JSON_BYTES + 1)
        if len(data) > MAX_JSON_BYTES:
            raise OrionError(f"{path}: more than the {MAX_JSON_BYTES} bytes a JSON file may have")
    except FileNotFoundError:
        raise OrionError(f"{path}: file not found") from None
    except IsADirectoryError:
        raise OrionError(f"{path}: is a folder, not a JSON file") from None
    except OSError as e:
        raise OrionError(f"{path}: cannot be read ({e.strerror})") from None
    return parse_json(data, path)


def parse_json(data: bytes, source: str | Path, error: type[OrionError] = OrionError) -> Any:
    """The JSON value of ``data``: UTF-8, strict JSON (no NaN or Infinity), at
    most ``MAX_JSON_DEPTH`` deep; an ``error`` naming ``source`` otherwise."""
    try:
        value = json.loads(data.decode("utf-8"), parse_constant=_reject_constant)
    except UnicodeDecodeError as e:
        raise error(f"{source}: not UTF-8 text (byte {e.start})") from None
    except RecursionError:
        raise error(f"{source}: nested more than {MAX_JSON_DEPTH} deep") from None
    except ValueError as e:
        raise error(f"{source}: not valid JSON ({e})") from None
    if _depth(value, MAX_JSON_DEPTH) > MAX_JSON_DEPTH:
        raise error(f"{source}: nested more than {MAX_JSON_DEPTH} deep")
    return value


def _location(loc: tuple) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out or "(top level)"


def validated(schema: type[M], value: Any, source: str | Path) -> M:
    """``value`` as ``schema``; one ``OrionError`` naming ``source`` and the
    first invalid field otherwise."""
    try:
        return schema.model_validate(value)
    except ValidationError as e:
        first = e.errors()[0]
        more = f" (and {e.error_count() - 1} more)" if e.error_count() > 1 else ""
        raise OrionError(f"{source}: {_location(first['loc'])}: {first['msg']}{more}") from None


def load_validated(schema: type[M], path: Path) -> M:
    """The JSON file ``path`` read (``read_json``) and validated as ``schema``."""
    return validated(schema, read_json(path), path)
